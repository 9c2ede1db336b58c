"""Crossing: two perpendicular streams crossing at the origin."""

from __future__ import annotations

import numpy as np

from .common import jitter, lanes, layout_radius
from .registry import register_scenario


@register_scenario("crossing", "two perpendicular streams crossing at the origin")
def layout(cfg, rng):
    n, rho, R = cfg.robots, layout_radius(cfg), cfg.detection_radius
    na = (n + 1) // 2  # stream A along +x, stream B along +y
    a, b = lanes(na, 1.5 * R), lanes(n - na, 1.5 * R)
    L = max(rho, max(np.max(np.abs(a)), np.max(np.abs(b), initial=0.0)) + 2 * R)
    starts = np.vstack([np.column_stack([np.full(na, -L), a]), np.column_stack([b, np.full(n - na, -L)])])
    goals = np.vstack([np.column_stack([np.full(na, L), a]), np.column_stack([b, np.full(n - na, L)])])
    return jitter(starts, rng), goals, None
