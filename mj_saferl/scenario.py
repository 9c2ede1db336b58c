"""The module ``mj_saferl.scenario`` of release 0.1, kept so that old imports work: its schema (Config,
resolve, TOML, validation) moved to :mod:`mj_saferl.config`, its layout generators to
:mod:`mj_saferl.scenarios`. New code imports from those. (``SERVO_LAG`` and ``DYNAMICS_DEFAULTS`` are gone:
the servo lag is each robot file's m / kv, ``RobotType.servo_lag``; the per-type defaults are
``RobotType.defaults`` in :mod:`mj_saferl.robots`.)"""

from .config import (
    FIELD_NAMES,
    PRESETS,
    STABILISER_SWITCHES,
    Config,
    ConfigError,
    load_toml,
    resolve,
    to_toml,
    validate,
)
from .scenarios import (
    DENSE_GOAL_SPACING,
    SCENARIOS,
    START_JITTER,
    Episode,
    dense_box,
    goal_positions,
    layout_radius,
    make_episode,
    random_starts,
    start_box,
    start_positions,
)

__all__ = [
    "FIELD_NAMES",
    "PRESETS",
    "STABILISER_SWITCHES",
    "Config",
    "ConfigError",
    "load_toml",
    "resolve",
    "to_toml",
    "validate",
    "DENSE_GOAL_SPACING",
    "SCENARIOS",
    "START_JITTER",
    "Episode",
    "dense_box",
    "goal_positions",
    "layout_radius",
    "make_episode",
    "random_starts",
    "start_box",
    "start_positions",
]
