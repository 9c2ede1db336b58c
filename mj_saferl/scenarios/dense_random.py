"""Dense random: random starts and random goals, packed at the density limit of Assumptions 2.1 and 2.4."""

from __future__ import annotations

import math

import numpy as np

from .common import random_starts
from .registry import register_scenario

DENSE_GOAL_SPACING = 1.05  # goals > 1.05 R apart (Assumption 2.4 with 5 % slack)


def dense_box(cfg) -> float:
    """Half-side of the square holding goals and starts, about the tightest random sequential packing
    reaches for N goals 1.05 R apart (each goal owns ~1.6 (1.05 R)^2 of area)."""
    if cfg.start_box is not None:
        return cfg.start_box
    return max(1.0, 0.5 * math.sqrt(1.6 * cfg.robots) * DENSE_GOAL_SPACING * cfg.detection_radius)


@register_scenario(
    "dense-random", "random starts and random goals, packed at the density limit of Assumptions 2.1 and 2.4"
)
def layout(cfg, rng):
    goals = random_starts(
        cfg.robots,
        dense_box(cfg),
        DENSE_GOAL_SPACING * cfg.detection_radius,
        np.random.default_rng([cfg.seed, 1]),
        max_tries=2000,
        what="goals",
    )  # their own stream
    starts = random_starts(cfg.robots, dense_box(cfg), cfg.start_separation, rng, max_tries=2000)
    return starts, goals, None
