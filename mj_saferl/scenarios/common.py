"""Helpers the layout functions share: the layout radius, the start square, seeded rejection sampling."""
from __future__ import annotations

import math

import numpy as np

from ..config import Config, ConfigError

START_JITTER = 0.1  # m, seeded jitter of the deterministic layouts so seeds differ


def layout_radius(cfg: Config) -> float:
    """The layout's radius: goal_circle_radius, or 4 m grown with N so neighbouring goals stay 1.5 R apart."""
    if cfg.goal_circle_radius is not None:
        return cfg.goal_circle_radius
    n = max(cfg.robots, 2)
    return max(4.0, 1.5 * cfg.detection_radius / (2 * math.sin(math.pi / n)))


def start_box(cfg: Config) -> float:
    return cfg.start_box if cfg.start_box is not None else layout_radius(cfg)


def lanes(n: int, spacing: float) -> np.ndarray:
    return (np.arange(n) - (n - 1) / 2) * spacing


def circle(cfg: Config) -> np.ndarray:
    """N points equally spaced on the layout circle (N, 2)."""
    n, rho = cfg.robots, layout_radius(cfg)
    ang = 2 * np.pi * np.arange(n) / n
    return rho * np.column_stack([np.cos(ang), np.sin(ang)])


def jitter(starts: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    return starts + rng.uniform(-START_JITTER, START_JITTER, size=starts.shape)


def random_starts(n: int, half_box: float, separation: float, rng: np.random.Generator,
                  max_tries: int = 200, what: str = "starts") -> np.ndarray:
    """n points uniform in [-half_box, half_box]^2, pairwise > separation apart (sequential rejection)."""
    pts = np.empty((n, 2))
    for i in range(n):
        for _ in range(max_tries):
            c = rng.uniform(-half_box, half_box, size=2)
            if i == 0 or np.min(np.linalg.norm(pts[:i] - c, axis=1)) > separation:
                pts[i] = c
                break
        else:
            raise ConfigError(f"start_box: could not place {n} {what} {separation:g} apart in "
                              f"[-{half_box:g}, {half_box:g}]^2; expected a larger start_box or fewer robots")
    return pts
