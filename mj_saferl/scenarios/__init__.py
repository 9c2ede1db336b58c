"""Scenario layouts: one module per registered layout function (paper, antipodal, head_on, crossing,
dense_random), the registry (:mod:`.registry`) and the seeded episode draw.

Add one with ``@register_scenario("name")`` on ``layout(cfg, rng) -> (starts, goals, headings)``, or name a
function by import path (``scenario = "mypkg.mymod:layout"``), which also reaches spawn and Ray workers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config import Config, ConfigError
from ..core.obstacles import Obstacle, arena_walls, pack, parse, surface_distance
from . import antipodal, crossing, dense_random, head_on, paper  # noqa: F401  (register the built-ins)
from . import blocks, corridor, doorway, warehouse  # noqa: F401  (the scenarios among obstacles)
from . import robotarium  # noqa: F401  (the Robotarium's home swap, with its physical numbers)
from .common import START_JITTER, layout_radius, random_starts, start_box
from .dense_random import DENSE_GOAL_SPACING, dense_box
from .registry import SCENARIOS, Scenario, checked_layout, get_scenario, register_scenario

__all__ = [
    "SCENARIOS",
    "Scenario",
    "register_scenario",
    "get_scenario",
    "Episode",
    "make_episode",
    "goal_positions",
    "start_positions",
    "layout_radius",
    "start_box",
    "random_starts",
    "dense_box",
    "START_JITTER",
    "DENSE_GOAL_SPACING",
    "episode_obstacles",
    "check_clear_of_obstacles",
    "obstacle_safety_distance",
    "obstacle_detection_radius",
]

_THROWAWAY = 2  # the stream of a layout whose starts are replaced by explicit ones


def goal_positions(cfg: Config) -> np.ndarray:
    """Goals (N, 2): explicit, or the scenario's layout (goals do not depend on the episode's rng)."""
    if cfg.goals is not None:
        return np.asarray(cfg.goals, dtype=float)
    return checked_layout(get_scenario(cfg.scenario), cfg, np.random.default_rng([cfg.seed, _THROWAWAY]))[1]


def _draw(cfg: Config, rng: np.random.Generator):
    """(starts, goals, headings or None): the layout with cfg's explicit starts / goals put in."""
    if cfg.starts is not None and cfg.goals is not None:
        return np.asarray(cfg.starts, dtype=float), np.asarray(cfg.goals, dtype=float), None
    sc = get_scenario(cfg.scenario)
    if cfg.starts is not None:  # the layout only for its goals: the episode's rng is not touched
        _, goals, _ = checked_layout(sc, cfg, np.random.default_rng([cfg.seed, _THROWAWAY]))
        return np.asarray(cfg.starts, dtype=float), goals, None
    starts, goals, headings = checked_layout(sc, cfg, rng)
    if cfg.goals is not None:
        goals = np.asarray(cfg.goals, dtype=float)
    return starts, goals, headings


def start_positions(cfg: Config, rng: np.random.Generator) -> np.ndarray:
    """Starts (N, 2): explicit, or the scenario's layout drawn from rng."""
    return _draw(cfg, rng)[0]


@dataclass(frozen=True)
class Episode:
    """The concrete initial condition of one episode: arrays, one row per robot."""

    starts: np.ndarray  # (N, 2)
    goals: np.ndarray  # (N, 2)
    headings: np.ndarray | None  # (N,) unicycle start headings
    goal_headings: np.ndarray | None  # (N,) for heading_mode "fixed"
    W0: np.ndarray  # (N, eta)
    obstacles: tuple[Obstacle, ...] = ()  # the scenario's, the config's and the arena's walls


def make_episode(cfg: Config, eta: int) -> Episode:
    """Draw the layout, then headings and W^(0), from ``np.random.default_rng(cfg.seed)``."""
    rng = np.random.default_rng(cfg.seed)
    starts, goals, layout_headings = _draw(cfg, rng)
    headings = goal_headings = None
    from ..robots import get_robot

    if get_robot(cfg.dynamics).heading:
        if cfg.headings is not None:
            headings = np.asarray(cfg.headings, dtype=float)
        elif layout_headings is not None:
            headings = layout_headings
        else:
            headings = rng.uniform(-np.pi, np.pi, size=cfg.robots)
        if cfg.goal_headings is not None:
            goal_headings = np.asarray(cfg.goal_headings, dtype=float)
        else:
            dp = goals - starts
            goal_headings = np.arctan2(dp[:, 1], dp[:, 0])
    W0 = (
        rng.normal(0.0, cfg.weight_init_std, size=(cfg.robots, eta))
        if cfg.weight_init_std > 0
        else np.zeros((cfg.robots, eta))
    )
    obstacles = episode_obstacles(cfg)
    check_clear_of_obstacles(cfg, starts, "start", obstacles)
    return Episode(starts, goals, headings, goal_headings, W0, obstacles)


# -- obstacles --------------------------------------------------------------------------------


def obstacle_safety_distance(cfg: Config) -> float:
    """r_o of obstacles that do not state their own: obstacle_safety_distance, else r."""
    return cfg.safety_distance if cfg.obstacle_safety_distance is None else cfg.obstacle_safety_distance


def obstacle_detection_radius(cfg: Config) -> float:
    """R_o, the range of the critic's obstacle term of (10): obstacle_detection_radius, else R."""
    return cfg.detection_radius if cfg.obstacle_detection_radius is None else cfg.obstacle_detection_radius


def episode_obstacles(cfg: Config) -> tuple[Obstacle, ...]:
    """Every static obstacle of the episode: the scenario's own, then the config's, then the arena's walls."""
    sc = get_scenario(cfg.scenario)
    out: tuple[Obstacle, ...] = tuple(sc.obstacles(cfg)) if sc.obstacles is not None else ()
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
                raise ConfigError(
                    f"obstacles: the {obstacles[k].kind} #{k} comes {d:.4g} m from the {what} of robot "
                    f"{i} at ({x:.4g}, {y:.4g}), expected > its safety distance r_o = {P.safe[k]:g} "
                    f"(Assumption {'2.1' if what == 'start' else '2.4'} extended to obstacles)"
                )
