"""Blocks: RVO2's Blocks example scaled to our robot, four groups crossing between four square obstacles."""

from __future__ import annotations

import math

import numpy as np

from ..core.obstacles import Obstacle
from .common import jitter
from .obstacle_common import GOAL_SPACING, OBSTACLE_DEFAULTS
from .registry import register_scenario


def _unit(cfg) -> float:
    """RVO2's length unit in metres: its agents are 10 apart, ours 1.05 R."""
    return GOAL_SPACING * cfg.detection_radius / 10.0


def obstacles(cfg):
    """RVO2's four squares [10, 40]^2 mirrored into each quadrant."""
    s = _unit(cfg)
    return tuple(
        Obstacle("box", centre=(qx * 25 * s, qy * 25 * s), half_sizes=(15 * s, 15 * s))
        for qx in (1, -1)
        for qy in (1, -1)
    )


def corners(cfg) -> np.ndarray:
    """RVO2's agents: blocks from (+-55, +-55) spaced 10, the robots dealt round-robin to the four corners."""
    s, n = _unit(cfg), cfg.robots
    side = math.ceil(math.sqrt(math.ceil(n / 4)))
    starts = np.zeros((n, 2))
    for i in range(n):
        g, k = i % 4, i // 4
        sx, sy = (1, 1, -1, -1)[g], (1, -1, 1, -1)[g]
        starts[i] = (sx * (55 + 10 * (k % side)) * s, sy * (55 + 10 * (k // side)) * s)
    return starts


@register_scenario(
    "blocks",
    "RVO2's Blocks: four groups cross to the opposite corners between four square obstacles",
    obstacles=obstacles,
    defaults=OBSTACLE_DEFAULTS,
)
def layout(cfg, rng):
    c = corners(cfg)
    return jitter(c, rng), -c, None  # RVO2: goal = -start
