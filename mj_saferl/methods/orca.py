"""ORCA (:class:`OrcaMethod`): the C++ RVO2 library (PyPI ``pyrvo``). Every call writes each agent's
position and measured velocity (unicycles: of p_l, with w from the heading change since the last
call), sets the preferred velocity, runs one ``do_step`` and returns RVO2's new velocities; RVO2's
own integration of the positions is overwritten at the next call. Neighbour distance R, time
horizon ``time_horizon`` (the method option), max speed vmax, time step dt. Preferred velocity:
:func:`goal_velocity` with gain 1 / max(ORCA_STOP_TIME, 2 dt): full speed vmax outside
vmax * 0.05 s of the goal (25 control periods at 2 ms), proportional inside, so it stops on the goal
without overshoot (gain * tau = 0.1: the servo loop is overdamped). Inactive robots are parked far
away, one 3 R apart from the next, with zero velocity. Obstacles go to RVO2's own obstacle API
(``add_obstacle`` polygons, ``process_obstacles``): each obstacle's containing polygon grown by
r_o - r/2, so that a planned disc kept off the polygon keeps its centre r_o + l + buffer off the surface.

Options (``[method]`` table, ``--set method.KEY=VALUE``): :class:`OrcaOptions`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import MethodSetup, check_range
from .planner import PlannerOptions, PointPlanner, goal_velocity

ORCA_STOP_TIME = 0.05  # s: the preferred velocity is proportional to the goal error within vmax * this
PARK = 1.0e3  # m: where ORCA keeps inactive robots


@dataclass(frozen=True)
class OrcaOptions(PlannerOptions):
    """ORCA's options: :class:`~mj_saferl.methods.planner.PlannerOptions` and RVO2's time horizon."""

    time_horizon: float = 2.0  # RVO2 time horizon tau (agents and obstacles), s

    def __post_init__(self):
        super().__post_init__()
        check_range(self, "time_horizon", 0.0, None, "s")


class OrcaMethod(PointPlanner):
    """ORCA (van den Berg et al. 2011) through RVO2; see the module docstring."""

    Options = OrcaOptions

    def __init__(self, setup: MethodSetup):
        super().__init__(setup)
        import pyrvo

        n = len(self.goals)
        self.tau = float(self.options.time_horizon)
        self.gain = 1.0 / max(ORCA_STOP_TIME, 2 * self.dt)
        self.sim = pyrvo.RVOSimulator(self.dt, self.R, max(n - 1, 1), self.tau, self.tau, self.radius, self.vmax)
        self.park = np.column_stack([PARK + 3 * self.R * np.arange(n), np.full(n, PARK)])
        for i in range(n):
            self.sim.add_agent(tuple(self.park[i]))
        if self.obstacles:
            from ..core.obstacles import polygon

            for o, r_o in zip(self.obstacles, self.packed.safe):
                self.sim.add_obstacle(polygon(o, inflate=max(0.0, r_o - setup.r / 2)))
            self.sim.process_obstacles()

    def _plan(self, points, velocities, active):
        pref = goal_velocity(points, self.goals, self.gain, self.vmax)
        pos = np.where(active[:, None], points, self.park).tolist()
        vel = np.where(active[:, None], velocities, 0.0).tolist()
        pref = np.where(active[:, None], pref, 0.0).tolist()
        sim = self.sim
        for i in range(len(pos)):
            sim.set_agent_position(i, pos[i])
            sim.set_agent_velocity(i, vel[i])
            sim.set_agent_pref_velocity(i, pref[i])
        sim.do_step()
        u = np.array([sim.get_agent_velocity(i).to_tuple() for i in range(len(pos))])
        u[~active] = 0.0
        return u

    def summary(self) -> dict:
        return {
            **super().summary(),
            "time_horizon": self.tau,
            "neighbour_distance": self.R,
            "preferred_velocity_gain": self.gain,
        }
