"""A scenario: goals on a circle, each robot starting half a radian behind its goal.

``scenario = "userext.ring:layout"``."""

import numpy as np


def layout(cfg, rng):
    """goals on a circle, starts half a radian behind them"""
    n = cfg.robots
    rho = max(4.0, 0.6 * n * cfg.detection_radius)  # goals > R apart (Assumption 2.4)
    a = 2 * np.pi * np.arange(n) / n
    goals = rho * np.column_stack([np.cos(a), np.sin(a)])
    starts = rho * np.column_stack([np.cos(a - 0.5), np.sin(a - 0.5)]) + rng.uniform(-0.05, 0.05, (n, 2))
    return starts, goals, None  # headings None: drawn by the episode for unicycles


layout.version = 1  # bump when a change alters the layouts of the same seeds
