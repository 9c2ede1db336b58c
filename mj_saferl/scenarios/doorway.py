"""Doorway: a wall along x = 0 with one gap 0.8 m wide at y = 0; the team passes from left to right."""

from __future__ import annotations

import math

import numpy as np

from ..core.obstacles import Obstacle
from .common import jitter
from .obstacle_common import GOAL_SPACING, OBSTACLE_DEFAULTS, grid
from .registry import register_scenario

GAP, HEIGHT = 0.8, 12.0  # m: the gap, and the wall's least length


def _team(cfg) -> np.ndarray:
    n = cfg.robots
    g = grid(n, max(1, math.ceil(math.sqrt(n / 2))), GOAL_SPACING * cfg.detection_radius)
    return g - (0.0, g[:, 1].max() / 2)


def obstacles(cfg):
    h = max(HEIGHT, 2 * float(np.max(np.abs(_team(cfg)[:, 1]))) + 4.0) / 2
    d = GAP / 2 + 0.01
    return (Obstacle("segment", a=(0.0, d), b=(0.0, h)), Obstacle("segment", a=(0.0, -h), b=(0.0, -d)))


@register_scenario(
    "doorway", "a team passes through a 0.8 m gap in a wall", obstacles=obstacles, defaults=OBSTACLE_DEFAULTS
)
def layout(cfg, rng):
    g = _team(cfg)
    return jitter(g * (-1, 1) - (1.5, 0), rng), g + (1.5, 0), None
