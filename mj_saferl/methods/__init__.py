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
Options: a factory may carry ``Options = SomeDataclass`` (or ``register_method(..., options=...)``); the
``[method]`` TOML table (``[method] name = "orca"  time_horizon = 3.0``), ``--set method.KEY=VALUE`` and
``Config(method=..., method_options={...})`` give its fields, checked by :func:`build_options` (unknown keys
with "did you mean", types from the annotations, ranges by the dataclass's ``__post_init__``, which raises
``ValueError("KEY: got ..., expected ...")``; :func:`check_range` writes such lines); the method reads them as
``setup.options``. The resolved options (defaults filled) are ``Config.method_options``, recorded in
config.toml and summary.json.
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

import dataclasses
import importlib
import types
import typing
import warnings
from dataclasses import dataclass, field
from typing import Any, Callable, Protocol, runtime_checkable

import numpy as np

from ..core.roadmap import KEEP_RIGHT


# critic-sat's own settings per dynamics, unless given (measured in docs/comparison.md): integrator Q = 25 I
# (full speed until ~0.2 m from the goal, as ORCA's preferred velocity), W^(0) its unconstrained optimum
# 5 ||z~||^2, the gyroscopic gain k = 1; unicycle Q = 25 I and W^(0) likewise, the roundabout at k = 2
# learning: the paper's on-trajectory law (23) at alpha = 0.1 from the unconstrained optimum sqrt(q) ||z~||^2: at the
# default alpha = 10 (23) on the saturated residual drags W^ away from it (the quadratic basis cannot hold the
# saturated value, which grows like q r^3 / (3 lambda) far out; measured: unicycle heading weights 5 -> 0.01 in a
# standoff, docs/saturation.md). Chosen on seeds 100-119, evaluated on 0-99 (docs/comparison.md). Round 3: the
# range of (10) R_rep = 0.2 m for integrators (= 2 r at the default r; sensing, the guard and Assumption 2.4 keep
# R): with R = 1 m the critic kept pairs >= 0.5 m apart and detoured (J above ORCA's in every cell,
# docs/saturation.md); unicycles R_rep = 0.3 m (0.2 m: antipodal swaps 11.1 s against 8.7 s at 0.3 m on the
# tuning seeds 100-103). Round 4: the unicycle's W^(0) without the paper's N(0, 0.1^2) noise (as the integrator's):
# the noise's heading-position cross weights times a position error of 20-80 m outweigh the heading weights, so a
# robot far from its goal held a heading up to 60 deg off its bearing for 20 s (N = 50 crossing seed 100: makespan
# 56.2 s -> 40.0 s, ORCA 39.6 s; docs/saturation.md). Round 5: the roadmap's passing side (docs/obstacles.md).
CRITIC_SAT_DEFAULTS = {
    "integrator": {
        "state_weight": 25.0,
        "weight_init_optimal": True,
        "rotation_gain": 1.0,
        "learning": "paper",
        "alpha": 0.1,
        "repulsion_radius": 0.2,
        "waypoint_passing_side": KEEP_RIGHT,
    },
    "unicycle": {
        "state_weight": 25.0,
        "weight_init_optimal": True,
        "rotation_gain": 2.0,
        "learning": "paper",
        "alpha": 0.1,
        "repulsion_radius": 0.35,
        "weight_init_std": 0.0,
        "waypoint_passing_side": KEEP_RIGHT,
    },
}


@dataclass(frozen=True)
class MethodSetup:
    """Everything a method may know before the episode starts (units: m, s, rad)."""

    config: Any  # the episode's Config (its method_options: also setup.options)
    dynamics: str  # "integrator" | "unicycle"
    goals: np.ndarray  # (N, 2)
    goal_headings: np.ndarray | None  # (N,) unicycle only
    R: float  # detection radius
    r: float  # safety distance (centre to centre; hulls have radius r/2)
    dt: float  # control period
    vmax: float | None  # speed limit (also the actuators' ctrlrange)
    turn_rate_max: float | None  # unicycle turn-rate limit
    obstacles: tuple = ()  # mj_saferl.core.obstacles.Obstacle's of the episode (static)
    options: Any = None  # the method's Options instance (None: its defaults, or it has none)


@runtime_checkable
class Method(Protocol):
    """What a method's factory returns: ``control`` once per control period (``summary`` is optional)."""

    def control(
        self, t: float, positions: np.ndarray, headings: np.ndarray | None, velocities: np.ndarray, active: np.ndarray
    ) -> np.ndarray:
        """u (N, m) from positions (N, 2) m, headings (N,) rad (None for integrators), velocities (N, 2) m/s
        and active (N,) bool; rows of inactive robots are ignored."""
        ...


@dataclass(frozen=True)
class MethodInfo:
    description: str
    factory: str | Callable | None  # "module:Class" (imported when used), a callable, or None (kernel)
    needs_vmax: bool = False
    extra: str | None = None  # the optional dependency group that provides it
    implies: dict = field(default_factory=dict)  # Config fields the method sets
    defaults: dict = field(default_factory=dict)  # {dynamics: {Config field: value}} set unless given
    options: type | None = None  # its options dataclass (None: the factory's ``Options`` attribute, if any)
    aliases: dict = field(default_factory=dict)  # deprecated flat Config keys of release 0.1 -> option names


METHODS: dict[str, MethodInfo] = {
    "critic": MethodInfo("the paper's safe critic: (21) with online learning (23) and the Section IV stabiliser", None),
    "critic+guard": MethodInfo(
        "the critic with the sampled-data safety guard between (21) and the actuators "
        "(beyond the paper; mj_saferl.guard)",
        None,
        needs_vmax=True,
        implies={"guard": True},
    ),
    "critic-sat": MethodInfo(
        "the saturation-aware critic (beyond the paper): input cost U(u) = 2 int lambda "
        "atanh(v/lambda) dv with lambda = vmax (and turn_rate_max), u = -lambda tanh(g^T dV/(2 "
        "lambda)), its Bellman residual and law (23); the gyroscopic term (integrator) or the "
        "turn-rate roundabout (unicycle); the sampled-data guard after it",
        None,
        needs_vmax=True,
        implies={"guard": True, "saturation_aware": True},
        defaults=CRITIC_SAT_DEFAULTS,
    ),
    "potential-optimal": MethodInfo(
        "(21) with the fixed value ||z~||^2 and no learning: the optimal unconstrained "
        "value for the integrator (u = -z~ - dV_ii/dp / 2); for the unicycle only a "
        "heuristic (not its optimum, docs/learning.md)",
        None,
    ),
    "orca": MethodInfo(
        "ORCA, the C++ RVO2 library through PyPI pyrvo; preferred velocity to the goal",
        "mj_saferl.methods.orca:OrcaMethod",
        needs_vmax=True,
        extra="baselines",
        aliases={"orca_time_horizon": "time_horizon", "si_projection": "si_projection"},
    ),
    "cbf": MethodInfo(
        "safety barrier certificates (Wang, Ames & Egerstedt 2017): a QP filter of the goal controller, centralised "
        "by default (one QP over all robots, as the Robotarium ships it); method.joint=false: one QP per robot",
        "mj_saferl.methods.cbf:CbfMethod",
        needs_vmax=True,
        extra="baselines",
        aliases={"cbf_gamma": "gamma", "si_projection": "si_projection"},
    ),
}
KERNEL_METHODS = ("critic", "critic+guard", "critic-sat", "potential-optimal")


def register_method(
    name: str, factory: str | Callable, description: str = "", needs_vmax: bool = False, options: type | None = None
) -> None:
    """Add a method: factory(setup) -> object with ``control``; ``Config(method=name)`` then runs it in this
    process (workers started by spawn or Ray do not see it: name the factory by import path there).
    ``options``: its options dataclass (default: the factory's ``Options`` attribute, if any)."""
    if name in KERNEL_METHODS:
        raise ValueError(f"method: {name!r} is built in and cannot be replaced")
    if is_import_path(name):
        raise ValueError(f"method: {name!r} looks like an import path; register it under a plain name")
    if options is not None and not dataclasses.is_dataclass(options):
        raise ValueError(f"options: got {options!r}, expected a dataclass (the method's options)")
    METHODS[name] = MethodInfo(description or name, factory, needs_vmax, options=options)


def is_import_path(name: str) -> bool:
    """ "pkg.mod:Attr": a method (or scenario, robot type) named by where it is defined."""
    module, sep, attr = name.partition(":")
    return bool(
        sep and module and attr and all(part.isidentifier() for part in module.split(".")) and attr.isidentifier()
    )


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

    raise ConfigError(
        f"method: got {name!r}{_suggest(name, METHODS)}, expected one of {sorted(METHODS)} "
        "or an import path 'package.module:Factory'"
    )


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
    if setup.options is None:  # the options of setup.config (a Config's method_options), else the defaults
        opts = build_options(name, getattr(setup.config, "method_options", None))
        if opts is not None:
            setup = dataclasses.replace(setup, options=opts)
    try:
        return factory(setup)
    except ImportError as exc:  # a factory that imports its package on construction (e.g. orca: pyrvo)
        hint = f" (pip install 'mj-saferl[{info.extra}]')" if info.extra else ""
        raise ImportError(f"method {name!r} needs a package that is not installed: {exc}{hint}") from None


# -- per-method options ----------------------------------------------------------------------------------


def check_range(options, name: str, low: float, high: float | None = None, unit: str = "") -> None:
    """For an options dataclass's ``__post_init__``: ValueError("name: got v, expected > low [unit]") unless
    low < v (<= high)."""
    v = getattr(options, name)
    unit = f" {unit}" if unit else ""
    if not v > low:
        raise ValueError(f"{name}: got {v!r}, expected > {low:g}{unit}")
    if high is not None and v > high:
        raise ValueError(f"{name}: got {v!r}, expected at most {high:g}{unit}")


def options_type(name: str) -> type | None:
    """The options dataclass of method ``name`` (registered or an import path), or None if it takes none."""
    info = method_info(name)
    if info.options is not None:
        return info.options
    factory = info.factory
    if isinstance(factory, str):
        from ..config import ConfigError

        module, _, attr = factory.partition(":")
        try:
            factory = getattr(importlib.import_module(module), attr)
        except (ImportError, AttributeError) as exc:
            hint = f" (pip install 'mj-saferl[{info.extra}]')" if info.extra else ""
            raise ConfigError(f"method: {name!r} cannot be imported ({factory}): {exc}{hint}") from None
    cls = getattr(factory, "Options", None) if factory is not None else None
    if cls is not None and not (isinstance(cls, type) and dataclasses.is_dataclass(cls)):
        from ..config import ConfigError

        raise ConfigError(f"method: {name!r} declares Options = {cls!r}, expected a dataclass")
    return cls


def _coerce_option(label: str, hint: Any, value: Any) -> Any:
    """One option checked against its annotation (float, int, bool, str, X | None; other types: as given)."""
    from ..config import ConfigError, _short

    args = typing.get_args(hint)
    if typing.get_origin(hint) in (typing.Union, types.UnionType) and type(None) in args:
        if value is None:
            return None
        rest = [a for a in args if a is not type(None)]
        hint = rest[0] if len(rest) == 1 else hint
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float, np.number)):
            raise ConfigError(f"{label}: got {_short(value)}, expected a number")
        if not np.isfinite(value):
            raise ConfigError(f"{label}: got {value!r}, expected a finite number")
        return float(value)
    if hint is int:
        if isinstance(value, bool) or not (
            isinstance(value, (int, np.integer)) or isinstance(value, float) and value.is_integer()
        ):
            raise ConfigError(f"{label}: got {_short(value)}, expected an integer")
        return int(value)
    if hint is bool and not isinstance(value, bool):
        raise ConfigError(f"{label}: got {_short(value)}, expected true or false")
    if hint is str and not isinstance(value, str):
        raise ConfigError(f"{label}: got {_short(value)}, expected a string")
    return value


def build_options(name: str, given: dict | None = None):
    """The options instance of method ``name`` from ``given`` ({option: value}, the ``[method]`` table), or
    None for a method without options. ConfigError in one line naming ``method.KEY`` for an unknown key (with
    "did you mean"), a wrong type or a value out of range."""
    from ..config import ConfigError, _short, _suggest

    if given is None:
        given = {}
    if not isinstance(given, dict):
        raise ConfigError(f"method_options: got {_short(given)}, expected a table of method {name!r}'s options")
    cls = options_type(name)
    if cls is None:
        if given:
            k = next(iter(given))
            where = (
                " (the critic's settings are Config fields, e.g. alpha)" if method_info(name).factory is None else ""
            )
            raise ConfigError(
                f"method.{k}: method {name!r} takes no options{where}, expected no [method] keys but name"
            )
        return None
    known = [f.name for f in dataclasses.fields(cls) if f.init]
    hints = typing.get_type_hints(cls)
    values = {}
    for k, v in given.items():
        if k not in known:
            raise ConfigError(
                f"method.{k}: unknown option of method {name!r}{_suggest(k, known)}, expected one of {known}"
            )
        values[k] = _coerce_option(f"method.{k}", hints.get(k), v)
    try:
        return cls(**values)
    except (ValueError, TypeError) as exc:  # the dataclass's own range checks: "KEY: got ..., expected ..."
        msg = str(exc)
        head = msg.split(":", 1)[0]
        raise ConfigError(f"method.{msg}" if head in known else f"method options of {name!r}: {msg}") from None


class ConfigDeprecationWarning(FutureWarning):
    """A spelling of release 0.1 that still works (shown to users of the CLI and of scripts alike)."""


def flat_aliases() -> set[str]:
    """The deprecated flat Config keys of every registered method (e.g. ``orca_time_horizon``)."""
    return {k for info in METHODS.values() for k in info.aliases}


def resolve_options(name: str, given: dict | None = None, flat: dict | None = None) -> dict | None:
    """``Config.method_options`` of method ``name``: ``given`` plus the deprecated flat keys ``flat`` that
    the method maps (one ConfigDeprecationWarning each), checked by :func:`build_options`, defaults filled."""
    if given is not None and not isinstance(given, dict):
        build_options(name, given)  # raises: names what was expected
    given = dict(given or {})
    aliases = METHODS[name].aliases if name in METHODS else {}
    for k, v in (flat or {}).items():
        target = aliases.get(k) or next(info.aliases[k] for info in METHODS.values() if k in info.aliases)
        if k in aliases:
            given.setdefault(target, v)  # the new spelling wins where both are given
            what = "mapped to it"
        else:
            what = f"ignored: method {name!r} has no such option"
        warnings.warn(
            f"{k}: a flat key of release 0.1, write method.{target} instead ([method] table in TOML, "
            f"--set method.{target}=...); {what}",
            ConfigDeprecationWarning,
            stacklevel=4,
        )
    opts = build_options(name, given)
    return None if opts is None else dataclasses.asdict(opts)
