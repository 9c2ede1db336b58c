"""Head-on: pairs of robots on parallel lanes driving straight at each other."""

from __future__ import annotations

import numpy as np

from .common import jitter, lanes, layout_radius
from .registry import register_scenario


@register_scenario("head-on", "pairs on parallel lanes driving straight at each other")
def layout(cfg, rng):
    n, rho = cfg.robots, layout_radius(cfg)
    y = lanes((n + 1) // 2, 1.5 * cfg.detection_radius)[np.arange(n) // 2]
    side = np.where(np.arange(n) % 2 == 0, -1.0, 1.0)
    starts = np.column_stack([side * rho, y + (side > 0) * 0.02])  # a 2 cm offset breaks the exact symmetry
    goals = np.column_stack([-side * rho, y])
    return jitter(starts, rng), goals, None
