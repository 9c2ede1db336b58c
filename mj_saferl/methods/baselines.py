"""The baselines' module of release 0.1, kept so that old imports work: ORCA now lives in
:mod:`mj_saferl.methods.orca`, the CBF filter in :mod:`mj_saferl.methods.cbf`, what they share in
:mod:`mj_saferl.methods.planner`."""

from .cbf import CBF_GAIN, CbfMethod, CbfOptions
from .orca import ORCA_STOP_TIME, PARK, OrcaMethod, OrcaOptions
from .planner import PlannerOptions, PointPlanner, goal_velocity, si_to_unicycle

_PointPlanner = PointPlanner  # its name in 0.1

__all__ = [
    "CBF_GAIN",
    "CbfMethod",
    "CbfOptions",
    "ORCA_STOP_TIME",
    "PARK",
    "OrcaMethod",
    "OrcaOptions",
    "PlannerOptions",
    "PointPlanner",
    "goal_velocity",
    "si_to_unicycle",
]
