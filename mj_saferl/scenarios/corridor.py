"""Corridor: two teams swap ends through a corridor 0.8 m wide (8 hull diameters at r = 0.1) and 4 m long."""

from __future__ import annotations

import math

import numpy as np

from ..core.obstacles import Obstacle
from .common import jitter
from .obstacle_common import GOAL_SPACING, OBSTACLE_DEFAULTS, grid
from .registry import register_scenario

WIDTH, LENGTH = 0.8, 4.0  # m


def obstacles(cfg):
    L, w = LENGTH / 2, WIDTH / 2 + 0.01  # the walls' inner faces at +-WIDTH / 2 (thickness 2 cm)
    return (Obstacle("segment", a=(-L, w), b=(L, w)), Obstacle("segment", a=(-L, -w), b=(L, -w)))


def _team(m: int, sp: float) -> np.ndarray:
    g = grid(m, max(2, math.ceil(math.sqrt(m))), sp)
    return g - (0.0, (g[:, 1].max() if m else 0.0) / 2)


@register_scenario(
    "corridor", "two teams swap ends through a corridor 0.8 m wide", obstacles=obstacles, defaults=OBSTACLE_DEFAULTS
)
def layout(cfg, rng):
    sp = GOAL_SPACING * cfg.detection_radius
    n = cfg.robots
    na = (n + 1) // 2
    A, B = _team(na, sp), _team(n - na, sp)
    x0 = LENGTH / 2 + 1.0
    starts = np.vstack([A * (-1, 1) - (x0, 0), B + (x0 + sp / 2, 0)])
    goals = np.vstack([A + (x0, 0), B * (-1, 1) - (x0 + sp / 2, 0)])
    return jitter(starts, rng), goals, None
