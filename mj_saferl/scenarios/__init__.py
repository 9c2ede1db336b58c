"""Scenario layouts: the start/goal generators of every registered scenario and the seeded episode draw."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..config import Config, ConfigError
from ..core.obstacles import Obstacle, arena_walls, parse, pack, surface_distance
from .obstacle_scenes import CLEARANCE, OBSTACLE_SCENES, sample_free, warehouse_shelves

SCENARIOS = {
    "paper": "goals equally spaced on a circle, random starts in a square (Section IV)",
    "antipodal": "starts on a circle, each goal diametrically opposite: the symmetric swap",
    "head-on": "pairs on parallel lanes driving straight at each other",
    "crossing": "two perpendicular streams crossing at the origin",
    "dense-random": "random starts and random goals, packed at the density limit of Assumptions 2.1 and 2.4",
    **{k: d for k, (_, d) in OBSTACLE_SCENES.items()},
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
    if cfg.scenario in OBSTACLE_SCENES:
        starts, goals, _ = OBSTACLE_SCENES[cfg.scenario][0](cfg)
        return starts, goals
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
    if cfg.scenario == "warehouse":
        shelves, half = warehouse_shelves(cfg)
        return sample_free(cfg.robots, half, DENSE_GOAL_SPACING * cfg.detection_radius, episode_obstacles(cfg),
                           obstacle_safety_distance(cfg) + CLEARANCE, np.random.default_rng([cfg.seed, 1]), "goals")
    return _layout(cfg)[1]


def start_positions(cfg: Config, rng: np.random.Generator) -> np.ndarray:
    """Starts (N, 2): explicit, random in the square ("paper"), or the layout with seeded jitter."""
    if cfg.starts is not None:
        return np.asarray(cfg.starts, dtype=float)
    starts, _ = _layout(cfg)
    if cfg.scenario == "dense-random":
        return random_starts(cfg.robots, dense_box(cfg), cfg.start_separation, rng, max_tries=2000)
    if cfg.scenario == "warehouse":
        shelves, half = warehouse_shelves(cfg)
        return sample_free(cfg.robots, half, cfg.start_separation, episode_obstacles(cfg),
                           obstacle_safety_distance(cfg) + CLEARANCE, rng, "starts")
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


@dataclass(frozen=True)
class Episode:
    """The concrete initial condition of one episode: arrays, one row per robot."""

    starts: np.ndarray          # (N, 2)
    goals: np.ndarray           # (N, 2)
    headings: np.ndarray | None  # (N,) unicycle start headings
    goal_headings: np.ndarray | None  # (N,) for heading_mode "fixed"
    W0: np.ndarray              # (N, eta)
    obstacles: tuple[Obstacle, ...] = ()   # the scenario's, the config's and the arena's walls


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
    obstacles = episode_obstacles(cfg)
    check_clear_of_obstacles(cfg, starts, "start", obstacles)
    return Episode(starts, goals, headings, goal_headings, W0, obstacles)


# -- obstacles --------------------------------------------------------------------------------

def obstacle_safety_distance(cfg: Config) -> float:
    """r_o of obstacles that do not state their own: obstacle_safety_distance, else r."""
    return cfg.safety_distance if cfg.obstacle_safety_distance is None else cfg.obstacle_safety_distance


def episode_obstacles(cfg: Config) -> tuple[Obstacle, ...]:
    """Every static obstacle of the episode: the scenario's own, then the config's, then the arena's walls."""
    out: tuple[Obstacle, ...] = ()
    if cfg.scenario in OBSTACLE_SCENES:
        out += tuple(OBSTACLE_SCENES[cfg.scenario][0](cfg)[2])
    out += parse(cfg.obstacles)
    if cfg.arena is not None:
        out += arena_walls(float(cfg.arena[0]), float(cfg.arena[1]))
    return out


def check_clear_of_obstacles(cfg: Config, points: np.ndarray, what: str, obstacles) -> None:
    """Assumptions 2.1 / 2.4 extended to obstacles: every start (and goal) strictly farther than r_o from
    every obstacle surface; else a ConfigError naming the robot, the obstacle and the distance."""
    if not obstacles:
        return
    P = pack(tuple(obstacles), obstacle_safety_distance(cfg), 1.0)
    for k in range(len(P.kind)):
        for i, (x, y) in enumerate(np.asarray(points, dtype=float)):
            d = surface_distance(P.kind[k], P.geo[k], x, y)[0]
            if d <= P.safe[k]:
                raise ConfigError(f"obstacles: the {obstacles[k].kind} #{k} comes {d:.4g} m from the {what} of robot "
                                  f"{i} at ({x:.4g}, {y:.4g}), expected > its safety distance r_o = {P.safe[k]:g} "
                                  f"(Assumption {'2.1' if what == 'start' else '2.4'} extended to obstacles)")
