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
Register a new one with :func:`register_method`, or name it by import path: ``method = "mypkg.mymod:MyMethod"``
(TOML, ``--set``, ``--method``, ``compare --methods``) imports it wherever the episode runs, also in
spawn and Ray workers, where a registration made at runtime in the parent process is unknown. A class
named by path may set ``needs_vmax = True``. :func:`mj_saferl.testing.check_method` checks a factory
against the :class:`Method` protocol.

``critic``, ``critic+guard`` and ``potential-optimal`` are the paper's controller (21)/(23), run by the
compiled episode kernel (``mj_saferl.kernel``) rather than through ``control``: ``critic+guard`` adds the
safety guard after it (``guard = true``), ``potential-optimal`` is (21) with the weights fixed at
W^T phi = ||z~||^2 and learning off: the optimal value of the unconstrained problem for the integrator, a
heuristic for the unicycle.
"""
from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from typing import Any, Callable, Protocol, runtime_checkable

import numpy as np


# critic-sat's own settings per dynamics, unless given (measured in docs/comparison.md): integrator Q = 25 I
# (full speed until ~0.2 m from the goal, as ORCA's preferred velocity), W^(0) its unconstrained optimum
# 5 ||z~||^2, the gyroscopic gain k = 1; unicycle the paper's Q = I and W^(0), the roundabout at k = 2
# learning: the paper's on-trajectory law (23) at alpha = 0.1 from the unconstrained optimum sqrt(q) ||z~||^2: at the
# default alpha = 10 (23) on the saturated residual drags W^ away from it (the quadratic basis cannot hold the
# saturated value, which grows linearly far out; measured: unicycle heading weights 5 -> 0.01 in a standoff,
# docs/saturation.md). Chosen on seeds 100-119, evaluated on 0-99 (docs/comparison.md).
CRITIC_SAT_DEFAULTS = {
    "integrator": {"state_weight": 25.0, "weight_init_optimal": True, "rotation_gain": 1.0, "learning": "paper",
                   "alpha": 0.1},
    "unicycle": {"state_weight": 25.0, "weight_init_optimal": True, "rotation_gain": 2.0, "learning": "paper",
                 "alpha": 0.1},
}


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
    obstacles: tuple = ()             # mj_saferl.core.obstacles.Obstacle's of the episode (static)


@runtime_checkable
class Method(Protocol):
    """What a method's factory returns: ``control`` once per control period (``summary`` is optional)."""

    def control(self, t: float, positions: np.ndarray, headings: np.ndarray | None, velocities: np.ndarray,
                active: np.ndarray) -> np.ndarray:
        """u (N, m) from positions (N, 2) m, headings (N,) rad (None for integrators), velocities (N, 2) m/s
        and active (N,) bool; rows of inactive robots are ignored."""
        ...


@dataclass(frozen=True)
class MethodInfo:
    description: str
    factory: str | Callable | None     # "module:Class" (imported when used), a callable, or None (kernel)
    needs_vmax: bool = False
    extra: str | None = None           # the optional dependency group that provides it
    implies: dict = field(default_factory=dict)   # Config fields the method sets
    defaults: dict = field(default_factory=dict)  # {dynamics: {Config field: value}} set unless given


METHODS: dict[str, MethodInfo] = {
    "critic": MethodInfo("the paper's safe critic: (21) with online learning (23) and the Section IV stabiliser", None),
    "critic+guard": MethodInfo("the critic with the sampled-data safety guard between (21) and the actuators "
                               "(beyond the paper; mj_saferl.guard)", None, needs_vmax=True, implies={"guard": True}),
    "critic-sat": MethodInfo("the saturation-aware critic (beyond the paper): input cost U(u) = 2 int lambda "
                             "atanh(v/lambda) dv with lambda = vmax (and turn_rate_max), u = -lambda tanh(g^T dV/(2 "
                             "lambda)), its Bellman residual and law (23); the gyroscopic term (integrator) or the "
                             "turn-rate roundabout (unicycle); the sampled-data guard after it",
                             None, needs_vmax=True, implies={"guard": True, "saturation_aware": True},
                             defaults=CRITIC_SAT_DEFAULTS),
    "potential-optimal": MethodInfo("(21) with the fixed value ||z~||^2 and no learning: the optimal unconstrained "
                                    "value for the integrator (u = -z~ - dV_ii/dp / 2); for the unicycle only a "
                                    "heuristic (not its optimum, docs/learning.md)", None),
    "orca": MethodInfo("ORCA, the C++ RVO2 library through PyPI pyrvo; preferred velocity to the goal",
                       "mj_saferl.baselines:OrcaMethod", needs_vmax=True, extra="baselines"),
    "cbf": MethodInfo("decentralised safety barrier certificates (Wang, Ames & Egerstedt 2017): a QP filter of "
                      "the goal controller", "mj_saferl.baselines:CbfMethod", needs_vmax=True, extra="baselines"),
}
KERNEL_METHODS = ("critic", "critic+guard", "critic-sat", "potential-optimal")


def register_method(name: str, factory: str | Callable, description: str = "", needs_vmax: bool = False) -> None:
    """Add a method: factory(setup) -> object with ``control``; ``Config(method=name)`` then runs it in this
    process (workers started by spawn or Ray do not see it: name the factory by import path there)."""
    if name in KERNEL_METHODS:
        raise ValueError(f"method: {name!r} is built in and cannot be replaced")
    if is_import_path(name):
        raise ValueError(f"method: {name!r} looks like an import path; register it under a plain name")
    METHODS[name] = MethodInfo(description or name, factory, needs_vmax)


def is_import_path(name: str) -> bool:
    """"pkg.mod:Attr": a method (or scenario, robot type) named by where it is defined."""
    module, sep, attr = name.partition(":")
    return bool(sep and module and attr and all(part.isidentifier() for part in module.split("."))
                and attr.isidentifier())


def import_path(name: str, field_: str = "method"):
    """The object at import path "pkg.mod:Attr"; ConfigError naming the field if it does not import."""
    from ..config import ConfigError

    module, _, attr = name.partition(":")
    try:
        mod = importlib.import_module(module)
    except ImportError as exc:
        raise ConfigError(f"{field_}: got {name!r}, could not import module {module!r}: {exc}") from None
    try:
        return getattr(mod, attr)
    except AttributeError:
        raise ConfigError(f"{field_}: got {name!r}, module {module!r} has no attribute {attr!r}") from None


def method_info(name: str) -> MethodInfo:
    """The registered method ``name`` or the factory at import path ``name`` ("pkg.mod:Class");
    ConfigError (with "did you mean") for anything else."""
    if name in METHODS:
        return METHODS[name]
    if is_import_path(name):
        obj = import_path(name)
        if not callable(obj):
            from ..config import ConfigError
            raise ConfigError(f"method: got {name!r}, which is not callable; expected a factory(setup) -> Method")
        doc = (getattr(obj, "__doc__", None) or name).strip().splitlines()[0]
        return MethodInfo(doc, name, needs_vmax=bool(getattr(obj, "needs_vmax", False)))
    from ..config import ConfigError, _suggest
    raise ConfigError(f"method: got {name!r}{_suggest(name, METHODS)}, expected one of {sorted(METHODS)} "
                      "or an import path 'package.module:Factory'")


def make_method(name: str, setup: MethodSetup):
    """The controller object of method ``name`` (registered, or an import path) for one episode."""
    info = method_info(name)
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
