"""Validated episode configuration, presets and TOML I/O.

A ``Config`` is resolved in layers: defaults -> per-dynamics defaults -> preset -> TOML file -> explicit
overrides. Every error names the field, the value received and what was expected.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import tomllib
import warnings
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from .core.controller import HEADING_MODES
from .core.critic import CRITIC_DEFAULTS, LEARNING_LAWS
from .core.roadmap import DEFAULT_CLEARANCE, WAYPOINT_MODES
from .robots.registry import MAX_SERVO_LAG
from .safety.guard import check_step_size


class ConfigError(ValueError):
    """Bad scenario input, reported in one line before anything runs."""


class AssumptionWarning(UserWarning):
    """The episode is well defined but outside a condition of the paper's convergence proof."""


@dataclass(frozen=True)
class Config:
    """Every parameter of an episode (units: metres, seconds, radians)."""

    dynamics: str = "integrator"  # robot type: see mj_saferl.robots.ROBOTS, or "pkg.mod:ROBOT"
    robots: int = 10  # N
    seed: int = 0  # seeds starts, headings and W^(0)
    duration: float = 20.0  # simulated seconds (an episode also ends when every robot has arrived)
    timestep: float = 0.002  # MuJoCo physics step
    control_period: float = 0.002  # Algorithm 1 period; a whole number of physics steps
    detection_radius: float = 1.0  # R
    safety_distance: float = 0.1  # r
    # the critic (defaults: core/critic.py CriticParams, the one place they are set)
    alpha: float = CRITIC_DEFAULTS.alpha  # learning rate of (23) (the paper's 0.001 is preset paper-*)
    F: float = CRITIC_DEFAULTS.F  # design parameter of (23)
    stabiliser: bool = CRITIC_DEFAULTS.stabiliser  # Section IV term with K = z~^T z~
    stabiliser_margin: float = CRITIC_DEFAULTS.stabiliser_margin  # c in the stabiliser switch (0 = the paper's)
    stabiliser_switch: str = CRITIC_DEFAULTS.stabiliser_switch  # Upsilon judges "applied" (21) or "goal" (20)
    learning: str = CRITIC_DEFAULTS.learning  # "paper" (23) | "extrapolated" (+ Bellman-error extrapolation)
    extrapolation_points: int = CRITIC_DEFAULTS.extrapolation_points  # P extrapolation states per robot
    extrapolation_radius: float = CRITIC_DEFAULTS.extrapolation_radius  # m, their distance from the goal
    extrapolation_gain: float = CRITIC_DEFAULTS.extrapolation_gain  # their learning rate / alpha
    extrapolation_per_step: int = CRITIC_DEFAULTS.extrapolation_per_step  # of the P, evaluated in turn
    weight_init_std: float = 0.0  # W^_i(0) ~ N(0, std^2); 0 gives W^(0) = 0
    scenario: str = "paper"  # layout generator: see SCENARIOS (ignored parts: explicit starts/goals)
    scenario_version: int | None = None  # the generator's version (None: this mj_saferl's; another one is refused)
    goal_circle_radius: float | None = None  # layout radius, m (None: 4, grown with N to keep Assumption 2.4)
    start_box: float | None = None  # "paper" starts uniform in [-start_box, start_box]^2 (None: = radius)
    start_separation: float = 0.5  # minimum distance between generated starts (> r)
    close_start: float | None = None  # "paper": place robot 1 this far from robot 0 (a forced close pair, > r)
    goal_radius: float = 1.0  # unicycle goal region: arriving robots leave the scene
    reach_tolerance: float = 0.05  # integrator counts as reached within this distance of its goal
    end_when_reached: bool = False  # end the episode once every robot is within reach_tolerance of its goal
    heading_mode: str = "bearing"  # unicycle q^d: "bearing" to the goal, or "fixed" goal_headings
    log_interval: float = 0.01  # seconds between logged samples
    stop_on_violation: bool = True  # end the episode at the first safety violation (else record it)
    vmax: float | None = None  # speed limit m/s (actuator ctrlrange; the guard's ||u|| bound); None (TOML, --set:
    # "none"): no limit. The built-in robot types default to 1 m/s (robots.DEFAULT_SPEED_LIMIT)
    turn_rate_max: float | None = None  # unicycle turn-rate limit rad/s (actuator ctrlrange); None ("none"): no
    # limit. The unicycle defaults to 4 rad/s (robots.DEFAULT_TURN_RATE_LIMIT)
    guard: bool = False  # sampled-data safety layer between (21) and the actuators (needs vmax; critic-sat sets it)
    guard_margin: float | None = None  # extra distance the guard keeps beyond r (default: see guard.py)
    guard_gamma: float = 0.5  # barrier decay of the guard, 0 < gamma <= 1
    starts: list | None = None  # explicit (N, 2) starts instead of the generator
    goals: list | None = None  # explicit (N, 2) goals instead of the circle
    headings: list | None = None  # explicit (N,) unicycle start headings (else uniform random)
    goal_headings: list | None = None  # explicit (N,) theta^d for heading_mode "fixed" (else start->goal)
    robot_file: str | None = None  # custom robot MJCF (default: the shipped one of the dynamics)
    obstacles: list | None = None  # static geometry: tables {kind = "disc" | "box" | "segment", ...}
    # (see mj_saferl.core.obstacles), added to the scenario's own
    arena: list | None = None  # [half_x, half_y]: four walls around [-half_x, half_x] x [-half_y, half_y]
    obstacle_safety_distance: float | None = None  # r_o, robot centre to obstacle surface (None: = r)
    obstacle_detection_radius: float | None = None  # R_o, range of the critic's obstacle term of (10) (None: = R)
    waypoints: str = "none"  # "roadmap": every method tracks the first vertex of its visibility-graph
    # path among the obstacles (core/roadmap.py) instead of its goal
    waypoint_clearance: float = DEFAULT_CLEARANCE  # m beyond r_o that the roadmap's segments keep
    waypoint_passing_side: float = 0.0  # 1/m: the roadmap's passing side (core/roadmap.py KEEP_RIGHT); 0: the
    # shortest path. critic-sat's default is KEEP_RIGHT; ORCA, the CBF and the critic keep the shortest path,
    # with which they do best (docs/obstacles.md, round 5)
    preset: str | None = None  # name of the preset this config started from (informational)
    method: str = "critic"  # controller: see mj_saferl.methods.METHODS. The built-in robot types default to
    # "critic-sat" (robots.DEFAULT_METHOD: with the guard); the paper's critic, unbounded: preset paper-*
    method_options: dict | None = None  # the method's own options: the [method] table, --set method.KEY=VALUE;
    # checked by its Options dataclass (mj_saferl.methods.build_options)
    saturation_aware: bool = False  # critic with the bounded-input cost U(u) (Abu-Khalaf & Lewis; needs vmax)
    state_weight: float = 1.0  # saturation-aware critic: state cost q ||z~||^2 (the paper's Q = I: 1)
    weight_init_optimal: bool = False  # W^(0) = sqrt(q) x the weights of ||z~||^2 (plus weight_init_std noise)
    rotation_gain: float = 0.0  # k of the gyroscopic term u_rot = -k J dV_ii/dp (unicycle: in omega)
    strict_assumptions: bool = False  # goals within R of each other (Assumption 2.4): refuse (true) or warn (false)
    repulsion_radius: float | None = None  # range of the repulsion (10), r < . <= R (None: = R, the paper's); sensing
    # and the guard still use R


STABILISER_SWITCHES = ("applied", "goal")
MAX_EXTRAPOLATION_POINTS = 256  # rows of prm; the loop evaluates extrapolation_per_step of them per step
FIELD_NAMES = tuple(f.name for f in fields(Config))
NO_LIMIT = "none"  # the value of an optional number field that means None where a layer would set one (TOML and
# --set cannot write None): vmax = "none" is no speed limit (resolve(vmax=None) means "not given")

# defaults that differ by robot type live with the type: mj_saferl.robots.<type>.ROBOT.defaults
# (robot types the kernel does not write out run the generic path, which has only the paper's law: their
# default is learning = "paper", see resolve)

# the paper's controller (21)/(23) without limits or guard, stated in full (the built-in robot types default to the
# bounded critic-sat): in the paper-* presets, the campaign modes' base (campaign.MODE_BASE) and the reproduction
# scripts
PAPER_CONTROLLER: dict[str, Any] = {"method": "critic", "vmax": NO_LIMIT, "turn_rate_max": NO_LIMIT, "guard": False}

PRESETS: dict[str, dict[str, Any]] = {
    # the paper's stated values (Section IV): R = 1, r = 0.1, alpha = 0.001, F = 0 / 0.1; its critic (21)/(23)
    # without speed or turn-rate limits and without the guard
    "paper-integrator": {
        **PAPER_CONTROLLER,
        "dynamics": "integrator",
        "detection_radius": 1.0,
        "safety_distance": 0.1,
        "alpha": 0.001,
        "F": 0.0,
        "weight_init_std": 0.0,
        "stabiliser_margin": 0.0,
        "learning": "paper",
    },
    "paper-unicycle": {
        **PAPER_CONTROLLER,
        "dynamics": "unicycle",
        "detection_radius": 1.0,
        "safety_distance": 0.1,
        "alpha": 0.001,
        "F": 0.1,
        "weight_init_std": 0.1,
        "goal_radius": 1.0,
        "learning": "paper",
        "stabiliser_margin": 0.0,
        "duration": 3000.0,
    },
}


def _suggest(key: str, options) -> str:
    close = difflib.get_close_matches(key, list(options), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def _check_keys(d: dict, where: str) -> None:
    from .methods import flat_aliases

    for k in d:
        if k not in FIELD_NAMES and k not in flat_aliases():  # (the flat method keys of 0.1: resolve maps them)
            raise ConfigError(
                f"{where}: unknown key {k!r}{_suggest(k, FIELD_NAMES)}; expected one of the Config fields"
            )


def _coerce(name: str, value: Any) -> Any:
    """Type-check one field; returns the value in its canonical type."""
    f = Config.__dataclass_fields__[name]
    t = str(f.type)
    if value is None:
        if "None" in t:
            return None
        raise ConfigError(f"{name}: got None, expected a value")
    t = t.replace(" | None", "")  # a given value of an optional field is checked as the field's type
    if isinstance(value, str) and value == NO_LIMIT and "None" in str(f.type) and t in ("float", "int"):
        return None  # "none": None, explicitly (e.g. vmax: no limit where the robot type's default is one)
    if name == "obstacles":  # a list of tables, each checked by its kind
        from .core.obstacles import ObstacleError, parse

        try:
            return [o.as_dict() for o in parse(value)]
        except ObstacleError as exc:
            raise ConfigError(str(exc)) from None
    if t == "int":
        if (
            isinstance(value, bool)
            or not isinstance(value, (int, np.integer))
            and not (isinstance(value, float) and value.is_integer())
        ):
            raise ConfigError(f"{name}: got {value!r}, expected an integer")
        return int(value)
    if t == "float":
        if isinstance(value, bool) or not isinstance(value, (int, float, np.number)):
            none = f' or "{NO_LIMIT}"' if "None" in str(f.type) else ""
            raise ConfigError(f"{name}: got {value!r}, expected a number{none}")
        v = float(value)
        if not math.isfinite(v):
            raise ConfigError(f"{name}: got {value!r}, expected a finite number")
        return v
    if t == "bool":
        if not isinstance(value, bool):
            raise ConfigError(f"{name}: got {value!r}, expected true or false")
        return value
    if t.startswith("str"):
        if not isinstance(value, str):
            raise ConfigError(f"{name}: got {value!r}, expected a string")
        return value
    if t.startswith("list"):
        if not isinstance(value, (list, tuple, np.ndarray)) or _has_non_number(value):
            raise ConfigError(f"{name}: got {_short(value)}, expected a list of numbers (not booleans or strings)")
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise ConfigError(f"{name}: got {_short(value)}, expected a list of numbers") from None
        if not np.all(np.isfinite(arr)):
            raise ConfigError(f"{name}: contains a non-finite number, expected finite numbers")
        return arr.tolist()
    return value


def _has_non_number(v, depth: int = 0) -> bool:
    """True if a nested list holds anything but ints and floats (booleans count as not numbers)."""
    if depth > 3:
        return True
    if isinstance(v, np.ndarray):
        return v.dtype.kind not in "iuf"
    if isinstance(v, (list, tuple)):
        return any(_has_non_number(x, depth + 1) for x in v)
    return isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating))


def _short(v) -> str:
    text = repr(v)
    return text if len(text) <= 80 else text[:77] + "..."


def resolve(
    dynamics: str | None = None, preset: str | None = None, file: str | Path | None = None, **overrides
) -> Config:
    """Build and validate a Config from the layers. ``overrides`` are Config fields (None = not given)."""
    layers: list[tuple[str, dict]] = []
    file_values: dict = {}
    if file is not None:
        if not isinstance(file, (str, Path)):
            raise ConfigError(f"file: got {file!r}, expected a path to a TOML file")
        file_values = load_toml(file)
    overrides = {k: v for k, v in overrides.items() if v is not None}
    _check_keys(overrides, "override")
    if preset is None:
        preset = overrides.pop("preset", None)
        if preset is None:
            preset = file_values.get("preset")
    if preset is not None and not isinstance(preset, str):
        raise ConfigError(f"preset: got {preset!r}, expected one of {sorted(PRESETS)}")
    if preset is not None and preset not in PRESETS:
        raise ConfigError(f"preset: got {preset!r}{_suggest(preset, PRESETS)}, expected one of {sorted(PRESETS)}")
    dyn = next(
        (
            d
            for d in (
                dynamics,
                overrides.get("dynamics"),
                file_values.get("dynamics"),
                PRESETS[preset].get("dynamics") if preset else None,
            )
            if d is not None
        ),
        "integrator",
    )
    if not isinstance(dyn, str):
        raise ConfigError(f"dynamics: got {dyn!r}, expected a robot type name or import path")
    from .robots import get_robot

    robot = get_robot(dyn)  # ConfigError (did you mean) if unknown
    if robot.kernel_model not in ("integrator", "unicycle"):  # the generic path has the paper's law only
        layers.append(("generic robot type", {"learning": "paper"}))
    layers.append(("dynamics defaults", robot.defaults))
    if preset:
        layers.append((f"preset {preset}", PRESETS[preset]))
    layers.append((str(file), file_values))
    layers.append(("override", overrides))
    values: dict[str, Any] = {}
    given_options: dict = {}  # the method's options merge across the layers, key by key
    for where, layer in layers:
        layer = dict(layer)
        opts = layer.pop("method_options", None)
        if opts is not None and not isinstance(opts, dict):
            raise ConfigError(f"method_options ({where}): got {_short(opts)}, expected a table of the method's options")
        given_options.update(opts or {})
        values.update(layer)
    values["dynamics"] = dyn
    values["preset"] = preset
    from .methods import METHODS, flat_aliases, resolve_options

    flat = {k: values.pop(k) for k in sorted(flat_aliases()) if k in values}
    if values.get("method") in METHODS:  # e.g. "critic+guard" implies guard = true
        values.update(METHODS[values["method"]].implies)
        # "critic-sat": its gains unless given (by a preset, the file or an override; they beat the robot type's
        # defaults, e.g. the unicycle's W^(0) noise weight_init_std = 0.1, which critic-sat sets to 0)
        given = {k for where, layer in layers[layers.index(("dynamics defaults", robot.defaults)) + 1 :] for k in layer}
        for k, v in METHODS[values["method"]].defaults.get(dyn, {}).items():
            if k not in given:
                values[k] = v
    scen = values.get("scenario", Config.scenario)
    if isinstance(scen, str):  # the scenario's own defaults (e.g. the roadmap among obstacles) unless given
        from .scenarios import get_scenario

        for k, v in get_scenario(scen).defaults.items():
            if k not in FIELD_NAMES:
                raise ConfigError(f"scenario {scen!r}: its default {k!r} is not a Config field, expected one of them")
            values.setdefault(k, v)
    for k in list(values):
        values[k] = _coerce(k, values[k])
    values["method_options"] = resolve_options(values.get("method", Config.method), given_options, flat)
    if values.get("scenario_version") is None:  # recorded, so that config.toml pins the generator
        from .scenarios import get_scenario

        values["scenario_version"] = get_scenario(values.get("scenario", Config.scenario)).version
    cfg = Config(**values)
    validate(cfg)
    return cfg


MAX_CONFIG_BYTES = 16 * 2**20  # a config file larger than this is refused (explicit starts of 100,000 robots fit)


def load_toml(path: str | Path) -> dict:
    path = Path(path)
    try:
        if path.is_dir():
            raise ConfigError(f"config: {path} is a directory, expected a TOML file")
        with open(path, "rb") as fh:
            raw = fh.read(MAX_CONFIG_BYTES + 1)  # never more (e.g. --config /dev/zero)
    except OSError as exc:
        raise ConfigError(f"config: cannot read {path}: {exc.strerror or exc}") from None
    except ValueError as exc:  # e.g. an embedded NUL in the path
        raise ConfigError(f"config: cannot read {str(path)!r}: {exc}") from None
    if len(raw) > MAX_CONFIG_BYTES:
        raise ConfigError(
            f"config {path}: larger than {MAX_CONFIG_BYTES // 2**20} MiB, expected a TOML file of at most that size"
        )
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(
            f"config {path}: not UTF-8 text (byte {exc.start}: {raw[exc.start : exc.start + 1]!r}), "
            "expected a TOML file"
        ) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"config {path}: malformed TOML: {exc}") from None
    except RecursionError:
        raise ConfigError(f"config {path}: nests too deeply, expected a flat TOML table of Config fields") from None
    table = data.get("method")
    if isinstance(table, dict):  # [method] name = "orca", then the method's own options
        table = dict(table)
        name = table.pop("name", None)
        if name is None:
            data.pop("method")
        else:
            data["method"] = name
        if "method_options" in data and not isinstance(data["method_options"], dict):
            raise ConfigError(f"config {path}: method_options: got {_short(data['method_options'])}, expected a table")
        data["method_options"] = {**data.get("method_options", {}), **table}
    _check_keys(data, f"config {path}")
    return data


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):  # an inline table (obstacles)
        return "{" + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"cannot write {v!r} as TOML")


def explicit_nones(cfg: Config) -> dict[str, str]:
    """{field: NO_LIMIT} for the fields that are None in ``cfg`` but that a layer resolve applies would set (the
    robot type's defaults, e.g. vmax; the preset; the method's implied settings and defaults; the scenario's):
    what a file or a task must state so that resolving it gives None again."""
    from .methods import METHODS
    from .robots import get_robot
    from .scenarios import get_scenario

    layers = [get_robot(cfg.dynamics).defaults, PRESETS.get(cfg.preset or "", {}), get_scenario(cfg.scenario).defaults]
    if cfg.method in METHODS:
        layers += [METHODS[cfg.method].implies, METHODS[cfg.method].defaults.get(cfg.dynamics, {})]
    set_by_layers = {k for layer in layers for k, v in layer.items() if v is not None}
    return {k: NO_LIMIT for k in FIELD_NAMES if k in set_by_layers and getattr(cfg, k) is None}


def to_toml(cfg: Config) -> str:
    """The fully resolved config; ``resolve(file=...)`` of this text gives back ``cfg``."""
    lines = ["# mj_saferl resolved configuration: mj-saferl run --config THIS_FILE repeats the run"]
    nones = explicit_nones(cfg)  # e.g. vmax = "none": unbounded where the robot type's default is a limit
    for k, v in dataclasses.asdict(cfg).items():
        if k in ("method", "method_options"):
            continue
        if v is not None:
            lines.append(f"{k} = {_toml_value(v)}")
        elif k in nones:
            lines.append(f"{k} = {_toml_value(nones[k])}")
    # the method and its own options: a table, after every top-level key
    lines += ["", "[method]", f"name = {_toml_value(cfg.method)}"]
    lines += [f"{k} = {_toml_value(v)}" for k, v in (cfg.method_options or {}).items() if v is not None]
    return "\n".join(lines) + "\n"


# -- validation -------------------------------------------------------------------------------

_DENSE_PAIRS = 1000  # up to this many points all pairs in NumPy (8 MB at most): importing scipy.spatial costs ~1 s


def _min_pair(points: np.ndarray):
    """(distance, i, j) of the closest pair (all pairs up to _DENSE_PAIRS points, else KD-tree nearest neighbours:
    O(N log N) time, O(N) memory)."""
    if len(points) <= _DENSE_PAIRS:
        diff = points[:, None, :] - points[None, :, :]
        d2 = np.einsum("ijk,ijk->ij", diff, diff)
        np.fill_diagonal(d2, np.inf)
        a, b = (int(x) for x in np.unravel_index(int(np.argmin(d2)), d2.shape))
        return float(np.sqrt(d2[a, b])), min(a, b), max(a, b)
    from scipy.spatial import cKDTree

    d, nn = cKDTree(points).query(points, k=2)
    i = int(np.argmin(d[:, 1]))
    j = int(nn[i, 1]) if nn[i, 1] != i else int(nn[i, 0])  # coincident points: either may come first
    return float(d[i, 1]), min(i, j), max(i, j)


def _check_points(name: str, value, n: int, width: int | None) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    want = (n, width) if width else (n,)
    if arr.shape != want:
        raise ConfigError(f"{name}: got shape {arr.shape}, expected {want} for robots = {n}")
    return arr


# size limits, checked before anything is allocated or built (each refused with the number)
MAX_ROBOTS = 10_000  # the largest scene measured to build and run here (docs/performance.md); MuJoCo's
# broad-phase arena grows with N^2 (~0.5 GB at 10,000)
MAX_LOG_BYTES = 4 * 2**30  # the preallocated log (raise log_interval for long or large runs)
MAX_LENGTH = 1e6  # m: any length (radii, boxes, separations, margins)
MAX_DURATION = 1e8  # s simulated
MIN_TIMESTEP = 1e-6  # s
MAX_TIMESTEP = MAX_SERVO_LAG  # s: a physics step resolves the robots' velocity servos (time constant <= this)
MAX_SEED = 2**63 - 1
_LENGTHS = (
    "detection_radius",
    "safety_distance",
    "goal_circle_radius",
    "start_box",
    "start_separation",
    "close_start",
    "goal_radius",
    "reach_tolerance",
    "guard_margin",
    "stabiliser_margin",
    "repulsion_radius",
)


def _check_limits(cfg: Config) -> None:
    if cfg.robots < 1:
        raise ConfigError(f"robots: got {cfg.robots}, expected >= 1")
    if cfg.robots > MAX_ROBOTS:
        raise ConfigError(
            f"robots: got {cfg.robots}, expected 1 to {MAX_ROBOTS:,} (the largest scene measured to "
            "build and run; MuJoCo's broad-phase memory grows with N^2)"
        )
    if not 0 <= cfg.seed <= MAX_SEED:
        raise ConfigError(f"seed: got {cfg.seed}, expected 0 to 2**63 - 1")
    for k in _LENGTHS:
        v = getattr(cfg, k)
        if v is not None and abs(v) > MAX_LENGTH:
            raise ConfigError(f"{k}: got {v!r}, expected at most {MAX_LENGTH:g} m")
    for k in ("duration", "timestep", "control_period", "log_interval"):
        if getattr(cfg, k) > MAX_DURATION:
            raise ConfigError(f"{k}: got {getattr(cfg, k)!r}, expected at most {MAX_DURATION:g} s")
    if 0 < cfg.timestep < MIN_TIMESTEP:  # (<= 0: the positivity check below says so)
        raise ConfigError(f"timestep: got {cfg.timestep!r}, expected >= {MIN_TIMESTEP:g} s")
    if cfg.timestep > MAX_TIMESTEP:
        raise ConfigError(
            f"timestep: got {cfg.timestep!r}, expected at most {MAX_TIMESTEP:g} s (the longest velocity-"
            "servo time constant m/kv a robot file may have: a longer physics step does not resolve the "
            "servos that make the robots follow u)"
        )
    for k in ("starts", "goals", "headings", "goal_headings"):
        v = getattr(cfg, k)
        if v is not None and np.abs(np.asarray(v, dtype=float)).max(initial=0.0) > MAX_LENGTH:
            raise ConfigError(f"{k}: a coordinate exceeds {MAX_LENGTH:g}, expected at most that")


def _check_log_size(cfg: Config) -> None:
    from .experiments.episode import log_bytes, log_samples

    dt = round(cfg.control_period / cfg.timestep) * cfg.timestep
    n_ctrl = round(cfg.duration / dt)
    if cfg.log_interval > max(cfg.duration, dt):
        raise ConfigError(f"log_interval: got {cfg.log_interval!r}, expected at most duration = {cfg.duration!r} s")
    log_every = max(1, round(cfg.log_interval / dt))
    from .robots import get_robot

    robot = get_robot(cfg.dynamics)
    need = log_bytes(cfg.robots, robot.dynamics.n, robot.basis_size, log_samples(n_ctrl, log_every))
    if need > MAX_LOG_BYTES:
        raise ConfigError(
            f"duration: {cfg.duration:g} s of {cfg.robots} robots logged every {log_every * dt:g} s "
            f"needs "
            f"{need / 2**30:.3g} GiB of log, expected at most {MAX_LOG_BYTES / 2**30:g} GiB; raise "
            "log_interval or shorten the run"
        )


def validate(cfg: Config) -> None:
    """Checks that need no simulation: ranges, sizes, shapes, and the paper's Assumptions 2.1 and 2.4."""
    _check_limits(cfg)
    from .scenarios import get_scenario, goal_positions

    positive = [
        "duration",
        "timestep",
        "control_period",
        "safety_distance",
        "alpha",
        "goal_circle_radius",
        "start_box",
        "goal_radius",
        "reach_tolerance",
        "log_interval",
    ]
    scenario = get_scenario(cfg.scenario)  # ConfigError (did you mean) if unknown
    if cfg.scenario_version is not None and cfg.scenario_version != scenario.version:
        raise ConfigError(
            f"scenario_version: got {cfg.scenario_version} for scenario {cfg.scenario!r}, expected "
            f"{scenario.version} (this mj_saferl's generator: the same seeds give other layouts)"
        )
    from .methods import method_info

    if method_info(cfg.method).needs_vmax and cfg.vmax is None:
        raise ConfigError(
            f"vmax: got None with method {cfg.method!r}, expected a speed limit in m/s (the method plans "
            "velocities up to it)"
        )
    from .methods import build_options

    build_options(cfg.method, cfg.method_options)  # its own dataclass: unknown keys, types, ranges
    for k in positive:
        if getattr(cfg, k) is not None and getattr(cfg, k) <= 0:
            raise ConfigError(f"{k}: got {getattr(cfg, k)!r}, expected > 0")
    for k in ("vmax", "turn_rate_max"):
        v = getattr(cfg, k)
        if v is not None and v <= 0:
            raise ConfigError(f"{k}: got {v!r}, expected > 0 (or leave it out for no limit)")
    if cfg.saturation_aware and cfg.vmax is None:
        raise ConfigError(
            "saturation_aware: true needs vmax (the bound lambda of the input cost U(u)), got vmax = None"
        )
    if cfg.state_weight != 1.0 and not cfg.saturation_aware:
        raise ConfigError(
            f"state_weight: got {cfg.state_weight!r} without saturation_aware, expected 1.0 (the paper's "
            "Q = I) or saturation_aware = true"
        )
    if cfg.state_weight <= 0:
        raise ConfigError(f"state_weight: got {cfg.state_weight!r}, expected > 0")
    if cfg.rotation_gain < 0:
        raise ConfigError(f"rotation_gain: got {cfg.rotation_gain!r}, expected >= 0")
    from .robots import get_robot

    robot = get_robot(cfg.dynamics)
    if cfg.turn_rate_max is not None and not robot.heading:
        raise ConfigError(
            f"turn_rate_max: given for dynamics {cfg.dynamics!r}, expected only with a robot type "
            "with a heading (e.g. 'unicycle')"
        )
    R, r = cfg.detection_radius, cfg.safety_distance
    if not R > r:  # (before the guard's checks, which assume it)
        raise ConfigError(f"detection_radius: got R = {R!r} with safety_distance r = {r!r}, expected R > r > 0")
    if not 0 < cfg.guard_gamma <= 1:  # checked with the guard off too: a value that would be wrong when on
        raise ConfigError(f"guard_gamma: got {cfg.guard_gamma!r}, expected 0 < gamma <= 1")
    if cfg.guard_margin is not None and cfg.guard_margin < 0:
        raise ConfigError(f"guard_margin: got {cfg.guard_margin!r}, expected >= 0")
    if cfg.guard:
        if robot.guard is None:
            raise ConfigError(
                f"guard: true with dynamics {cfg.dynamics!r}, which the guard does not support; expected guard = false"
            )
        if cfg.vmax is None:
            raise ConfigError("guard: true needs vmax (the guard bounds ||u|| <= vmax), got vmax = None")
        # the robot file's own servo lag m/kv (the episode re-checks on the scene it builds); loading it is the
        # first check of robot_file when the guard is on (the default since critic-sat), so its error is a field's
        from .sim import ModelError

        try:
            lag = robot.servo_lag(cfg.robot_file)
        except ModelError as exc:
            raise ConfigError(f"robot_file: got {cfg.robot_file!r}: {exc}") from None
        reason = check_step_size(
            cfg.safety_distance,
            cfg.detection_radius,
            cfg.control_period,
            lag,
            cfg.vmax,
            cfg.guard_margin,
            cfg.timestep,
            cfg.turn_rate_max if robot.guard == "unicycle" else None,
        )
        if reason:
            raise ConfigError(f"guard: this configuration cannot be made safe: {reason}")
    if cfg.weight_init_std < 0:
        raise ConfigError(f"weight_init_std: got {cfg.weight_init_std!r}, expected >= 0")
    if cfg.repulsion_radius is not None and not r < cfg.repulsion_radius <= R:
        raise ConfigError(
            f"repulsion_radius: got {cfg.repulsion_radius!r}, expected safety_distance r = {r!r} < it "
            f"<= detection_radius R = {R!r} (or None: = R)"
        )
    ratio = cfg.control_period / cfg.timestep
    if abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio) or round(ratio) < 1:
        raise ConfigError(
            f"control_period: got {cfg.control_period!r} with timestep {cfg.timestep!r}, "
            "expected a whole multiple (>= 1) of the timestep"
        )
    if not cfg.duration >= cfg.control_period:
        raise ConfigError(
            f"duration: got {cfg.duration!r} with control_period {cfg.control_period!r}, expected "
            ">= control_period (at least one control step)"
        )
    _check_log_size(cfg)
    if cfg.stabiliser_switch not in STABILISER_SWITCHES:
        raise ConfigError(f"stabiliser_switch: got {cfg.stabiliser_switch!r}, expected one of {STABILISER_SWITCHES}")
    if cfg.learning not in LEARNING_LAWS:
        raise ConfigError(
            f"learning: got {cfg.learning!r}{_suggest(cfg.learning, LEARNING_LAWS)}, expected one of {LEARNING_LAWS}"
        )
    from .robots import get_robot as _get_robot

    if cfg.learning != "paper" and _get_robot(cfg.dynamics).kernel_model not in ("integrator", "unicycle"):
        raise ConfigError(
            f"learning: got {cfg.learning!r} for robot type {cfg.dynamics!r}, which runs the generic "
            "path (the paper's law only); expected 'paper'"
        )
    if not 1 <= cfg.extrapolation_points <= MAX_EXTRAPOLATION_POINTS:
        raise ConfigError(
            f"extrapolation_points: got {cfg.extrapolation_points!r}, expected 1 .. {MAX_EXTRAPOLATION_POINTS}"
        )
    if not 1 <= cfg.extrapolation_per_step <= cfg.extrapolation_points:
        raise ConfigError(
            f"extrapolation_per_step: got {cfg.extrapolation_per_step!r}, expected 1 .. "
            f"extrapolation_points = {cfg.extrapolation_points}"
        )
    for k in ("extrapolation_radius", "extrapolation_gain"):
        if not getattr(cfg, k) > 0:
            raise ConfigError(f"{k}: got {getattr(cfg, k)!r}, expected > 0")
    if cfg.stabiliser_margin < 0:
        raise ConfigError(f"stabiliser_margin: got {cfg.stabiliser_margin!r}, expected >= 0")
    if cfg.heading_mode not in HEADING_MODES:
        raise ConfigError(f"heading_mode: got {cfg.heading_mode!r}, expected one of {HEADING_MODES}")
    if cfg.close_start is not None and not r < cfg.close_start:
        raise ConfigError(
            f"close_start: got {cfg.close_start!r}, expected > safety_distance r = {r!r} (Assumption 2.1)"
        )
    if cfg.start_separation <= r and cfg.starts is None:
        raise ConfigError(f"start_separation: got {cfg.start_separation!r}, expected > safety_distance r = {r!r}")
    n = cfg.robots
    if cfg.starts is not None:
        _check_points("starts", cfg.starts, n, 2)
    if cfg.goals is not None:
        _check_points("goals", cfg.goals, n, 2)
    for name in ("headings", "goal_headings"):
        if getattr(cfg, name) is not None:
            if not robot.heading:
                raise ConfigError(
                    f"{name}: given for dynamics {cfg.dynamics!r}, expected only with a robot type "
                    "with a heading (e.g. 'unicycle')"
                )
            _check_points(name, getattr(cfg, name), n, None)
    if scenario.check is not None:  # the scenario's own preconditions (e.g. room for the starts)
        scenario.check(cfg)
    goals = goal_positions(cfg)
    if cfg.arena is not None:
        _check_points("arena", cfg.arena, 2, None)
        if min(cfg.arena) <= 0:
            raise ConfigError(f"arena: got {cfg.arena!r}, expected [half_x, half_y] both > 0")
    if cfg.obstacle_safety_distance is not None and cfg.obstacle_safety_distance <= 0:
        raise ConfigError(f"obstacle_safety_distance: got {cfg.obstacle_safety_distance!r}, expected > 0")
    if cfg.obstacle_detection_radius is not None:
        r_o = cfg.safety_distance if cfg.obstacle_safety_distance is None else cfg.obstacle_safety_distance
        if not r_o < cfg.obstacle_detection_radius <= R:
            raise ConfigError(
                f"obstacle_detection_radius: got {cfg.obstacle_detection_radius!r}, expected "
                f"obstacle_safety_distance r_o = {r_o:g} < R_o <= detection_radius R = {R:g}"
            )
    if cfg.waypoints not in WAYPOINT_MODES:
        raise ConfigError(f"waypoints: got {cfg.waypoints!r}, expected one of {WAYPOINT_MODES}")
    if not cfg.waypoint_clearance > 0:
        raise ConfigError(f"waypoint_clearance: got {cfg.waypoint_clearance!r}, expected > 0 m")
    if not (math.isfinite(cfg.waypoint_passing_side) and cfg.waypoint_passing_side >= 0):
        raise ConfigError(
            f"waypoint_passing_side: got {cfg.waypoint_passing_side!r}, expected a finite number >= 0 (1/m; 0: the "
            "shortest path)"
        )
    from .scenarios import check_clear_of_obstacles, episode_obstacles

    obstacles = episode_obstacles(cfg)
    R_o = R if cfg.obstacle_detection_radius is None else cfg.obstacle_detection_radius
    from .core.obstacles import parse

    for m, o in enumerate(parse(cfg.obstacles)):  # the config's own tables (a scenario's have no r_o of their own)
        if o.safety_distance is not None and not o.safety_distance < R_o:
            raise ConfigError(
                f"obstacles[{m}].safety_distance: got {o.safety_distance!r}, expected < the obstacle "
                f"detection radius R_o = {R_o:g}"
            )
    check_clear_of_obstacles(cfg, goals, "goal", obstacles)
    if cfg.starts is not None:
        check_clear_of_obstacles(cfg, np.asarray(cfg.starts, dtype=float), "start", obstacles)
    if n > 1:
        d, i, j = _min_pair(goals)
        if d <= R:  # Assumption 2.4: goals outside each other's detection disc
            msg = (
                f"goals: robots {i} and {j} have goals {d:.4g} apart, expected > detection_radius "
                f"R = {R:g} (Assumption 2.4)"
            )
            if cfg.strict_assumptions:
                raise ConfigError(msg)
            # a condition of the convergence proof only: safety (the barrier of (10)) does not use it
            warnings.warn(
                f"{msg}: running anyway, but the paper's convergence guarantee does not apply "
                "(strict_assumptions = true refuses it)",
                AssumptionWarning,
                stacklevel=3,
            )
        if cfg.starts is not None:
            d, i, j = _min_pair(np.asarray(cfg.starts, dtype=float))
            if d <= r:  # Assumption 2.1: p(0) in Theta
                raise ConfigError(
                    f"starts: robots {i} and {j} start {d:.4g} apart, expected > safety_distance "
                    f"r = {r:g} (Assumption 2.1)"
                )
