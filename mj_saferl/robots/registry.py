"""The robot-type registry: one :class:`RobotType` per kind of robot, everything about it in one place.

A robot type holds its dynamics (f, g of (1) and the state map), its MJCF robot file and how the file's
joints and actuators map to (z, u), its Config defaults, its critic basis size, whether the safety guard
supports it, its render hints, and the kernel model it runs on: ``"integrator"`` and ``"unicycle"`` are the
kernel's written-out fast paths (f = 0); ``"generic"`` runs (22)/(23), the stabiliser and (21) on the
registered f and g (:mod:`mj_saferl.core.generic`) once per control period, with physics, audit and logging
still in the kernel.

Register one with :func:`register_robot`, or name it by import path (``dynamics = "mypkg.myrobot:ROBOT"``),
which also reaches spawn and Ray workers.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from ..core.basis import QuadraticBasis
from ..core.dynamics import Dynamics

MODELS_DIR = Path(__file__).resolve().parents[1] / "models"  # the shipped MJCF files (package data)
KERNEL_MODELS = ("integrator", "unicycle", "generic")
MAX_SERVO_LAG = 0.01  # s: velocity servos must follow u within this time constant (m / kv of a robot file;
# also the longest physics step, config.MAX_TIMESTEP)
# the built-in robot types' real limits by default (their defaults; None in a Config: no limit, the paper's setting
# kept in the paper-* presets): Robotarium-like bounded actuation, and the limits of docs/comparison.md
DEFAULT_SPEED_LIMIT = 1.0  # m/s: Config.vmax of "integrator" and "unicycle"
DEFAULT_TURN_RATE_LIMIT = 4.0  # rad/s: Config.turn_rate_max of "unicycle"
DEFAULT_METHOD = "critic-sat"  # their controller: the saturation-aware critic, with the guard (methods.METHODS)
ROBOT_PREFIX = "robot{}_"  # element names of robot i in a scene: robot_name(3, "hull") = "robot3_hull"


def robot_name(i: int, part: str) -> str:
    """The scene's name of robot i's element ``part`` (a name in the robot file)."""
    return ROBOT_PREFIX.format(i) + part


DRIVES = ("direct", "unicycle")


@dataclass(frozen=True)
class RobotType:
    """name: registry key (Config.dynamics); dynamics: f, g, n, m; file: MJCF robot file (relative: in
    mj_saferl/models); joints: (x slide, y slide[, yaw hinge]); actuators: velocity servos x, y (world
    frame)[, yaw]; drive: "direct" (servo targets = the world velocity f + g u of the joints) or "unicycle"
    (u = (v, omega) -> (v cos th, v sin th, omega)); kernel_model: see the module docstring; defaults: Config
    values of this robot type (below presets and files); guard: the safety guard's model ("integrator",
    "unicycle") or None (unsupported); removes_at_goal: robots inside their goal region leave the scene
    (Section IV-B); render: hints for the video (heading_marker: draw the heading)."""

    name: str
    dynamics: Dynamics
    file: str
    joints: tuple[str, ...]
    actuators: tuple[str, ...]
    drive: str = "direct"
    kernel_model: str = "generic"
    defaults: dict = field(default_factory=dict)
    guard: str | None = None
    removes_at_goal: bool = False
    render: dict = field(default_factory=dict)
    body: str = "base"
    hull: str = "hull"
    description: str = ""

    def __post_init__(self):
        if self.kernel_model not in KERNEL_MODELS:
            raise ValueError(f"kernel_model: got {self.kernel_model!r}, expected one of {KERNEL_MODELS}")
        if self.drive not in DRIVES:
            raise ValueError(f"drive: got {self.drive!r}, expected one of {DRIVES}")
        if self.dynamics.n not in (2, 4) or self.dynamics.m != 2:
            raise ValueError(
                f"dynamics: got n = {self.dynamics.n}, m = {self.dynamics.m}; expected planar robots: "
                "n = 2 (x, y) or n = 4 (x, y, cos th, sin th), m = 2"
            )
        if len(self.joints) != (3 if self.heading else 2):
            raise ValueError(f"joints: got {self.joints}, expected (x, y{', yaw' if self.heading else ''})")

    @property
    def heading(self) -> bool:
        """The state carries a heading: z = (x, y, cos th, sin th)."""
        return self.dynamics.n == 4

    @property
    def basis_size(self) -> int:
        """eta, the size of the critic's quadratic basis (14)."""
        return QuadraticBasis(self.dynamics.n).eta

    @property
    def path(self) -> Path:
        p = Path(self.file)
        return p if p.is_absolute() else MODELS_DIR / p

    def servo_lag(self, robot_file: str | Path | None = None) -> float:
        """Time constant m / kv (s) of the translational velocity servos, read off the compiled MJCF file
        (this type's, or robot_file): the model file is where the gains are stated."""
        return _servo_lag(self, str(Path(robot_file).resolve()) if robot_file else str(self.path))

    def ctrl_limits(self, vmax, turn_rate_max) -> tuple:
        """Per actuator, the bound of its ctrlrange (None: unlimited)."""
        return (vmax, vmax, turn_rate_max) if len(self.actuators) == 3 else (vmax,) * len(self.actuators)


_SERVO_LAGS: dict[tuple, float] = {}


def _servo_lag(robot: RobotType, path: str) -> float:
    key = (robot.name, robot.joints, robot.actuators, robot.body, path)
    if key not in _SERVO_LAGS:
        from ..sim import Sim  # MuJoCo: only when a servo lag is asked for (guard, baselines)

        _SERVO_LAGS[key] = Sim(robot, 1, hull_radius=0.05, timestep=0.002, robot_file=Path(path)).servo_lag()
    return _SERVO_LAGS[key]


ROBOTS: dict[str, RobotType] = {}


def register_robot(robot: RobotType) -> RobotType:
    """Add a robot type; ``Config(dynamics=robot.name)`` then runs it in this process."""
    if robot.name in ROBOTS and ROBOTS[robot.name] is not robot:
        raise ValueError(f"dynamics: {robot.name!r} is already registered")
    ROBOTS[robot.name] = robot
    return robot


def get_robot(name: str) -> RobotType:
    """The registered robot type, or the RobotType at import path "pkg.mod:NAME"; ConfigError otherwise."""
    from ..config import ConfigError, _suggest
    from ..methods import import_path, is_import_path

    if name in ROBOTS:
        return ROBOTS[name]
    if is_import_path(name):
        rt = import_path(name, "dynamics")
        if not isinstance(rt, RobotType):
            raise ConfigError(
                f"dynamics: got {name!r}, which is a {type(rt).__name__}; expected a mj_saferl.robots.RobotType"
            )
        return rt
    raise ConfigError(
        f"dynamics: got {name!r}{_suggest(str(name), ROBOTS)}, expected one of {sorted(ROBOTS)} "
        "or an import path 'package.module:ROBOT'"
    )
