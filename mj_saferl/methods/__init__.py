"""Controllers behind one small interface, so that every method runs on the same episodes.

A method is built once per episode from a :class:`MethodSetup` and then called once per control
period with what a robot's sensors give (positions, headings, velocities; all robots' rows, but a
decentralised method reads only neighbours inside R):

    class MyMethod:
        def __init__(self, setup: MethodSetup): ...
        def control(self, t, positions, headings, velocities, active) -> np.ndarray:  # u, (N, m)
        def summary(self) -> dict: ...   # optional: extra facts for summary.json["method_info"]

u is what the actuators of the dynamics take: integrator (v_x, v_y) m/s; unicycle (forward speed m/s,
turn rate rad/s). Rows of inactive robots (arrived unicycles that left the scene) are ignored.
Register a new one with :func:`register_method`; ``Config.method`` names it.

``critic``, ``critic+guard`` and ``potential-optimal`` are the paper's controller (21)/(23), run by the
compiled episode kernel (``mj_saferl.kernel``) rather than through ``control``: ``critic+guard`` adds the
safety guard after it (``guard = true``), ``potential-optimal`` is (21) with the weights fixed at the
optimal value function of the unconstrained problem and learning off.
"""
from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np


@dataclass(frozen=True)
class MethodSetup:
    """Everything a method may know before the episode starts (units: m, s, rad)."""

    config: Any                       # the episode's Config (method options live there)
    dynamics: str                     # "integrator" | "unicycle"
    goals: np.ndarray                 # (N, 2)
    goal_headings: np.ndarray | None  # (N,) unicycle only
    R: float                          # detection radius
    r: float                          # safety distance (centre to centre; hulls have radius r/2)
    dt: float                         # control period
    vmax: float | None                # speed limit (also the actuators' ctrlrange)
    turn_rate_max: float | None       # unicycle turn-rate limit


@dataclass(frozen=True)
class MethodInfo:
    description: str
    factory: str | Callable | None     # "module:Class" (imported when used), a callable, or None (kernel)
    needs_vmax: bool = False
    extra: str | None = None           # the optional dependency group that provides it
    implies: dict = field(default_factory=dict)   # Config fields the method sets


METHODS: dict[str, MethodInfo] = {
    "critic": MethodInfo("the paper's safe critic: (21) with online learning (23) and the Section IV stabiliser", None),
    "critic+guard": MethodInfo("the critic with the sampled-data safety guard between (21) and the actuators "
                               "(beyond the paper; mj_saferl.guard)", None, needs_vmax=True, implies={"guard": True}),
    "potential-optimal": MethodInfo("(21) with the optimal unconstrained value ||z~||^2 and no learning "
                                    "(integrator: u = -z~ - dV_ii/dp / 2)", None),
    "orca": MethodInfo("ORCA, the C++ RVO2 library through PyPI pyrvo; preferred velocity to the goal",
                       "mj_saferl.baselines:OrcaMethod", needs_vmax=True, extra="baselines"),
    "cbf": MethodInfo("decentralised safety barrier certificates (Wang, Ames & Egerstedt 2017): a QP filter of "
                      "the goal controller", "mj_saferl.baselines:CbfMethod", needs_vmax=True, extra="baselines"),
}
KERNEL_METHODS = ("critic", "critic+guard", "potential-optimal")


def register_method(name: str, factory: str | Callable, description: str = "", needs_vmax: bool = False) -> None:
    """Add a method: factory(setup) -> object with ``control``; ``Config(method=name)`` then runs it."""
    if name in KERNEL_METHODS:
        raise ValueError(f"method: {name!r} is built in and cannot be replaced")
    METHODS[name] = MethodInfo(description or name, factory, needs_vmax)


def make_method(name: str, setup: MethodSetup):
    """The controller object of method ``name`` for one episode."""
    info = METHODS[name]
    factory = info.factory
    if factory is None:
        raise ValueError(f"method: {name!r} runs in the episode kernel, not through make_method")
    if isinstance(factory, str):
        module, _, attr = factory.partition(":")
        try:
            factory = getattr(importlib.import_module(module), attr)
        except ImportError as exc:
            hint = f" (pip install 'mj-saferl[{info.extra}]')" if info.extra else ""
            raise ImportError(f"method {name!r} needs a package that is not installed: {exc}{hint}") from None
    try:
        return factory(setup)
    except ImportError as exc:   # a factory that imports its package on construction (e.g. orca: pyrvo)
        hint = f" (pip install 'mj-saferl[{info.extra}]')" if info.extra else ""
        raise ImportError(f"method {name!r} needs a package that is not installed: {exc}{hint}") from None
