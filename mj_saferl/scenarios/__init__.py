"""Scenario layouts: the start/goal generators of every registered scenario and the seeded episode draw."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..config import Config, ConfigError

SCENARIOS = {
    "paper": "goals equally spaced on a circle, random starts in a square (Section IV)",
    "antipodal": "starts on a circle, each goal diametrically opposite: the symmetric swap",
    "head-on": "pairs on parallel lanes driving straight at each other",
    "crossing": "two perpendicular streams crossing at the origin",
    "dense-random": "random starts and random goals, packed at the density limit of Assumptions 2.1 and 2.4",
}

START_JITTER = 0.1  # m, seeded jitter of the deterministic layouts so seeds differ


# -- generators -------------------------------------------------------------------------------

def layout_radius(cfg: Config) -> float:
    """The layout's radius: goal_circle_radius, or 4 m grown with N so neighbouring goals stay 1.5 R apart."""
    if cfg.goal_circle_radius is not None:
        return cfg.goal_circle_radius
    n = max(cfg.robots, 2)
    return max(4.0, 1.5 * cfg.detection_radius / (2 * math.sin(math.pi / n)))


def start_box(cfg: Config) -> float:
    return cfg.start_box if cfg.start_box is not None else layout_radius(cfg)


def _lanes(n: int, spacing: float) -> np.ndarray:
    return (np.arange(n) - (n - 1) / 2) * spacing


def _layout(cfg: Config):
    """Deterministic (starts or None, goals) of the scenario, before seeded jitter."""
    n, rho, R = cfg.robots, layout_radius(cfg), cfg.detection_radius
    if cfg.scenario == "dense-random":
        return None, None   # drawn in goal_positions / start_positions
    if cfg.scenario in ("paper", "antipodal"):
        ang = 2 * np.pi * np.arange(n) / n
        circle = rho * np.column_stack([np.cos(ang), np.sin(ang)])
        if cfg.scenario == "paper":
            return None, circle
        return circle, -circle
    lane = 1.5 * R
    if cfg.scenario == "head-on":
        y = _lanes((n + 1) // 2, lane)[np.arange(n) // 2]
        side = np.where(np.arange(n) % 2 == 0, -1.0, 1.0)
        starts = np.column_stack([side * rho, y + (side > 0) * 0.02])   # a 2 cm offset breaks the exact symmetry
        goals = np.column_stack([-side * rho, y])
        return starts, goals
    # crossing: stream A along +x, stream B along +y
    na = (n + 1) // 2
    a, b = _lanes(na, lane), _lanes(n - na, lane)
    L = max(rho, max(np.max(np.abs(a)), np.max(np.abs(b), initial=0.0)) + 2 * R)
    starts = np.vstack([np.column_stack([np.full(na, -L), a]), np.column_stack([b, np.full(n - na, -L)])])
    goals = np.vstack([np.column_stack([np.full(na, L), a]), np.column_stack([b, np.full(n - na, L)])])
    return starts, goals


DENSE_GOAL_SPACING = 1.05  # dense-random: goals > 1.05 R apart (Assumption 2.4 with 5 % slack)


def dense_box(cfg: Config) -> float:
    """dense-random: half-side of the square holding goals and starts, about the tightest random
    sequential packing reaches for N goals 1.05 R apart (each goal owns ~1.6 (1.05 R)^2 of area)."""
    if cfg.start_box is not None:
        return cfg.start_box
    return max(1.0, 0.5 * math.sqrt(1.6 * cfg.robots) * DENSE_GOAL_SPACING * cfg.detection_radius)


def goal_positions(cfg: Config) -> np.ndarray:
    """Goals (N, 2): explicit, or the scenario's layout (deterministic in cfg; dense-random draws
    them from its own stream of cfg.seed)."""
    if cfg.goals is not None:
        return np.asarray(cfg.goals, dtype=float)
    if cfg.scenario == "dense-random":
        rng = np.random.default_rng([cfg.seed, 1])
        return random_starts(cfg.robots, dense_box(cfg), DENSE_GOAL_SPACING * cfg.detection_radius, rng,
                             max_tries=2000, what="goals")
    return _layout(cfg)[1]


def start_positions(cfg: Config, rng: np.random.Generator) -> np.ndarray:
    """Starts (N, 2): explicit, random in the square ("paper"), or the layout with seeded jitter."""
    if cfg.starts is not None:
        return np.asarray(cfg.starts, dtype=float)
    starts, _ = _layout(cfg)
    if cfg.scenario == "dense-random":
        return random_starts(cfg.robots, dense_box(cfg), cfg.start_separation, rng, max_tries=2000)
    if starts is None:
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
                raise ConfigError(f"close_start: could not place robot 1 {cfg.close_start:g} m from robot 0 clear of "
                                  f"the others; expected a larger start_box")
        return starts
    return starts + rng.uniform(-START_JITTER, START_JITTER, size=starts.shape)


def random_starts(n: int, half_box: float, separation: float, rng: np.random.Generator,
                  max_tries: int = 200, what: str = "starts") -> np.ndarray:
    """n points uniform in [-half_box, half_box]^2, pairwise > separation apart (sequential rejection).

    O(n): a candidate is tested only against the points in its 3 x 3 block of grid cells of side >= separation,
    which holds every point within separation of it, so the accepted points (and the draws) are exactly those
    of testing against all points."""
    pts = np.empty((n, 2))
    cell = separation * (1.0 + 1e-9) if separation > 0 else 1.0
    grid: dict[tuple[int, int], list[tuple[float, float]]] = {}
    for i in range(n):
        for _ in range(max_tries):
            c = rng.uniform(-half_box, half_box, size=2)
            x, y = float(c[0]), float(c[1])
            cx, cy = math.floor(x / cell), math.floor(y / cell)
            # sqrt(dx*dx + dy*dy): the same float operations as np.linalg.norm(..., axis=1) of a pair
            if all(math.sqrt((px - x) * (px - x) + (py - y) * (py - y)) > separation
                   for gx in (cx - 1, cx, cx + 1) for gy in (cy - 1, cy, cy + 1) for px, py in grid.get((gx, gy), ())):
                pts[i] = c
                grid.setdefault((cx, cy), []).append((x, y))
                break
        else:
            raise ConfigError(f"start_box: could not place {n} {what} {separation:g} apart in "
                              f"[-{half_box:g}, {half_box:g}]^2; expected a larger start_box or fewer robots")
    return pts


@dataclass(frozen=True)
class Episode:
    """The concrete initial condition of one episode: arrays, one row per robot."""

    starts: np.ndarray          # (N, 2)
    goals: np.ndarray           # (N, 2)
    headings: np.ndarray | None  # (N,) unicycle start headings
    goal_headings: np.ndarray | None  # (N,) for heading_mode "fixed"
    W0: np.ndarray              # (N, eta)


def make_episode(cfg: Config, eta: int) -> Episode:
    """Draw starts, headings and W^(0) from ``np.random.default_rng(cfg.seed)``."""
    rng = np.random.default_rng(cfg.seed)
    goals = goal_positions(cfg)
    starts = start_positions(cfg, rng)
    headings = goal_headings = None
    if cfg.dynamics == "unicycle":
        headings = (np.asarray(cfg.headings, dtype=float) if cfg.headings is not None
                    else rng.uniform(-np.pi, np.pi, size=cfg.robots))
        if cfg.goal_headings is not None:
            goal_headings = np.asarray(cfg.goal_headings, dtype=float)
        else:
            dp = goals - starts
            goal_headings = np.arctan2(dp[:, 1], dp[:, 0])
    W0 = rng.normal(0.0, cfg.weight_init_std, size=(cfg.robots, eta)) if cfg.weight_init_std > 0 else np.zeros(
        (cfg.robots, eta))
    return Episode(starts, goals, headings, goal_headings, W0)
