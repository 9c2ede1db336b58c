"""Warehouse: a grid of shelves (2 m x 0.5 m boxes, 1.5 m aisles), random starts and goals in the aisles."""

from __future__ import annotations

import math

import numpy as np

from ..core.obstacles import Obstacle
from .obstacle_common import CLEARANCE, GOAL_SPACING, OBSTACLE_DEFAULTS, sample_free
from .registry import register_scenario


def shelves(cfg):
    """The shelves (at least 3 x 4, grown with N) and the half-sizes of the floor they stand on."""
    cols = max(3, math.ceil(math.sqrt(cfg.robots / 2.5)))
    rows = max(4, math.ceil(cfg.robots / (2.5 * cols)) + 1)
    xs = (np.arange(cols) - (cols - 1) / 2) * 3.5
    ys = (np.arange(rows) - (rows - 1) / 2) * 2.0
    boxes = tuple(Obstacle("box", centre=(float(x), float(y)), half_sizes=(1.0, 0.25)) for x in xs for y in ys)
    return boxes, (float(xs.max()) + 2.5, float(ys.max()) + 1.5)


def obstacles(cfg):
    return shelves(cfg)[0]


@register_scenario(
    "warehouse",
    "random starts and goals in the aisles of a grid of shelves",
    obstacles=obstacles,
    defaults=OBSTACLE_DEFAULTS,
)
def layout(cfg, rng):
    from . import episode_obstacles, obstacle_safety_distance

    _, half = shelves(cfg)
    obs, clear = episode_obstacles(cfg), obstacle_safety_distance(cfg) + CLEARANCE
    goals = sample_free(
        cfg.robots,
        half,
        GOAL_SPACING * cfg.detection_radius,
        obs,
        clear,
        np.random.default_rng([cfg.seed, 1]),
        "goals",
        "warehouse",
    )  # their own stream
    starts = sample_free(cfg.robots, half, cfg.start_separation, obs, clear, rng, "starts", "warehouse")
    return starts, goals, None
