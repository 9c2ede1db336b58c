"""The paper's scenario (Section IV): goals equally spaced on a circle, random starts in a square."""

from __future__ import annotations

import math

import numpy as np

from ..config import ConfigError
from .common import circle, random_starts, start_box
from .registry import register_scenario


def check(cfg) -> None:
    """The generator must be able to place N starts: a rough packing bound."""
    n = cfg.robots
    if cfg.starts is None and n > 1:
        box = start_box(cfg)
        if n * (cfg.start_separation**2) * 0.9 > (2 * box) ** 2:
            raise ConfigError(
                f"start_box: got {box!r}, too small to place {n} starts "
                f"{cfg.start_separation:g} apart; expected >= "
                f"{math.sqrt(n * 0.9) * cfg.start_separation / 2:.3g}"
            )


@register_scenario("paper", "goals equally spaced on a circle, random starts in a square (Section IV)", check=check)
def layout(cfg, rng):
    starts = random_starts(cfg.robots, start_box(cfg), cfg.start_separation, rng)
    if cfg.close_start is not None and cfg.robots >= 2:
        # robot 1 next to robot 0; keep it clear of the others (resample the direction if needed)
        for _ in range(100):
            ang = rng.uniform(-np.pi, np.pi)
            c = starts[0] + cfg.close_start * np.array([np.cos(ang), np.sin(ang)])
            others = np.delete(starts, [0, 1], axis=0)
            if len(others) == 0 or np.min(np.linalg.norm(others - c, axis=1)) > cfg.start_separation:
                starts[1] = c
                break
        else:
            raise ConfigError(
                f"close_start: could not place robot 1 {cfg.close_start:g} m from robot 0 clear of "
                f"the others; expected a larger start_box"
            )
    return starts, circle(cfg), None
