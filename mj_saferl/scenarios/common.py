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


def max_separated_points(half_box: float, separation: float) -> int:
    """An upper bound on how many points a square [-half_box, half_box]^2 holds pairwise >= separation apart:
    Groemer's inequality for a convex region of area A and perimeter P, n <= 2 A / (sqrt(3) d^2) + P / (2 d) + 1
    (H. Groemer 1960; equality for hexagonal packings), whatever the placement method."""
    side = 2.0 * half_box
    return int(math.floor(2.0 * side * side / (math.sqrt(3.0) * separation**2) + 2.0 * side / separation + 1.0))


def random_starts(
    n: int, half_box: float, separation: float, rng: np.random.Generator, max_tries: int = 200, what: str = "starts"
) -> np.ndarray:
    """n points uniform in [-half_box, half_box]^2, pairwise > separation apart (sequential rejection).

    O(n): a candidate is tested only against the points in its 3 x 3 block of grid cells of side >= separation,
    which holds every point within separation of it, so the accepted points (and the draws) are exactly those
    of testing against all points."""
    if separation > 0 and n > max_separated_points(half_box, separation):  # impossible: refused at once
        raise ConfigError(
            f"start_box: {n} {what} {separation:g} apart do not fit in [-{half_box:g}, {half_box:g}]^2 "
            f"(at most {max_separated_points(half_box, separation):,} by Groemer's packing bound); "
            "expected a larger start_box or fewer robots"
        )
    pts = np.empty((n, 2))
    cell = separation * (1.0 + 1e-9) if separation > 0 else 1.0
    grid: dict[tuple[int, int], list[tuple[float, float]]] = {}
    for i in range(n):
        for _ in range(max_tries):
            c = rng.uniform(-half_box, half_box, size=2)
            x, y = float(c[0]), float(c[1])
            cx, cy = math.floor(x / cell), math.floor(y / cell)
            # sqrt(dx*dx + dy*dy): the same float operations as np.linalg.norm(..., axis=1) of a pair
            if all(
                math.sqrt((px - x) * (px - x) + (py - y) * (py - y)) > separation
                for gx in (cx - 1, cx, cx + 1)
                for gy in (cy - 1, cy, cy + 1)
                for px, py in grid.get((gx, gy), ())
            ):
                pts[i] = c
                grid.setdefault((cx, cy), []).append((x, y))
                break
        else:
            raise ConfigError(
                f"start_box: could not place {n} {what} {separation:g} apart in "
                f"[-{half_box:g}, {half_box:g}]^2; expected a larger start_box or fewer robots"
            )
    return pts
