"""Scenarios among static obstacles: blocks (RVO2's Blocks example), corridor, doorway, warehouse.

Each scene is a function of the config: ``(starts or None, goals or None, obstacles)``; None starts/goals
are drawn at random by the episode (warehouse). Lengths scale with the detection radius R so that
neighbouring goals stay more than R apart (Assumption 2.4) at the default R = 1 m.
"""
from __future__ import annotations

import math

import numpy as np

from ..config import Config, ConfigError
from ..core.obstacles import Obstacle

GOAL_SPACING = 1.05   # x R: grid spacing of the teams (Assumption 2.4 with 5 % slack)
CLEARANCE = 0.3       # m beyond r_o: generated starts and goals keep this far from every obstacle surface


def _grid(n: int, cols: int, spacing: float) -> np.ndarray:
    """n points on a grid of `cols` columns (x) growing in rows (y), lower-left corner at the origin."""
    k = np.arange(n)
    return np.column_stack([(k % cols) * spacing, (k // cols) * spacing]).astype(float)


def blocks(cfg: Config):
    """RVO2's Blocks example scaled to our robot: four groups in the corners of the square, each crossing
    to the opposite corner between four square obstacles. RVO2: agents 10 apart in 5 x 5 blocks from
    (+-55, +-55), goals at -start, obstacles the squares [10, 40]^2 mirrored into each quadrant; here the
    unit is s = 1.05 R / 10 so the agents' spacing is 1.05 R."""
    s = GOAL_SPACING * cfg.detection_radius / 10.0
    n = cfg.robots
    per = math.ceil(n / 4)
    side = math.ceil(math.sqrt(per))
    starts = np.zeros((n, 2))
    for i in range(n):
        g, k = i % 4, i // 4                        # round-robin over the four corners
        sx, sy = (1, 1, -1, -1)[g], (1, -1, 1, -1)[g]
        starts[i] = (sx * (55 + 10 * (k % side)) * s, sy * (55 + 10 * (k // side)) * s)
    obstacles = tuple(Obstacle("box", centre=(qx * 25 * s, qy * 25 * s), half_sizes=(15 * s, 15 * s))
                      for qx in (1, -1) for qy in (1, -1))
    return starts, -starts, obstacles


def corridor(cfg: Config, width: float = 0.8, length: float = 4.0):
    """Two teams swap through a corridor `width` m wide (8 hull diameters at r = 0.1) and `length` m long:
    team A starts left of it and ends right, team B the reverse."""
    sp = GOAL_SPACING * cfg.detection_radius
    n = cfg.robots
    na = (n + 1) // 2
    def team(m):
        g = _grid(m, max(2, math.ceil(math.sqrt(m))), sp)
        return g - (0.0, (g[:, 1].max() if m else 0.0) / 2)
    A, B = team(na), team(n - na)
    x0 = length / 2 + 1.0
    a_start, a_goal = A * (-1, 1) - (x0, 0), A + (x0, 0)
    b_start, b_goal = B + (x0 + sp / 2, 0), B * (-1, 1) - (x0 + sp / 2, 0)
    starts, goals = np.vstack([a_start, b_start]), np.vstack([a_goal, b_goal])
    L, w = length / 2, width / 2
    walls = (Obstacle("segment", a=(-L, w + 0.01), b=(L, w + 0.01)),
             Obstacle("segment", a=(-L, -w - 0.01), b=(L, -w - 0.01)))
    return starts, goals, walls


def doorway(cfg: Config, gap: float = 0.8, height: float = 12.0):
    """A wall along x = 0 with one gap `gap` m wide at y = 0; the team passes from left to right."""
    sp = GOAL_SPACING * cfg.detection_radius
    n = cfg.robots
    cols = max(1, math.ceil(math.sqrt(n / 2)))
    g = _grid(n, cols, sp)
    g = g - (0.0, g[:, 1].max() / 2)
    starts = g * (-1, 1) - (1.5, 0)
    goals = g + (1.5, 0)
    h = max(height, 2 * float(np.max(np.abs(g[:, 1]))) + 4.0) / 2
    d = gap / 2 + 0.01
    walls = (Obstacle("segment", a=(0.0, d), b=(0.0, h)), Obstacle("segment", a=(0.0, -h), b=(0.0, -d)))
    return starts, goals, walls


def warehouse_shelves(cfg: Config):
    """A grid of shelves (2 m x 0.5 m boxes), 1.5 m aisles, sized for N (at least 3 x 4)."""
    cols = max(3, math.ceil(math.sqrt(cfg.robots / 2.5)))
    rows = max(4, math.ceil(cfg.robots / (2.5 * cols)) + 1)
    xs = (np.arange(cols) - (cols - 1) / 2) * 3.5
    ys = (np.arange(rows) - (rows - 1) / 2) * 2.0
    shelves = tuple(Obstacle("box", centre=(float(x), float(y)), half_sizes=(1.0, 0.25)) for x in xs for y in ys)
    half = (float(xs.max()) + 2.5, float(ys.max()) + 1.5)
    return shelves, half


def warehouse(cfg: Config):
    """Shelves as warehouse_shelves; starts and goals drawn at random in the aisles (see sample_free)."""
    shelves, _ = warehouse_shelves(cfg)
    return None, None, shelves


def sample_free(n: int, half: tuple[float, float], separation: float, obstacles, clearance: float,
                rng: np.random.Generator, what: str) -> np.ndarray:
    """n points uniform in the rectangle, pairwise > separation apart and > clearance from every obstacle
    surface (sequential rejection with a cell grid: O(n) expected)."""
    from ..core.obstacles import pack, surface_distance

    P = pack(tuple(obstacles), 0.0, clearance)
    h = separation
    cells: dict[tuple[int, int], list[int]] = {}
    pts = np.empty((n, 2))
    for i in range(n):
        for _ in range(5000):
            c = rng.uniform((-half[0], -half[1]), half)
            key = (int(c[0] // h), int(c[1] // h))
            near = [j for dx in (-1, 0, 1) for dy in (-1, 0, 1) for j in cells.get((key[0] + dx, key[1] + dy), ())]
            if near and np.min(np.linalg.norm(pts[near] - c, axis=1)) <= separation:
                continue
            if any(surface_distance(P.kind[k], P.geo[k], c[0], c[1])[0] <= clearance for k in range(len(P.kind))):
                continue
            pts[i] = c
            cells.setdefault(key, []).append(i)
            break
        else:
            raise ConfigError(f"robots: could not place {n} {what} {separation:g} m apart among the obstacles of "
                              f"scenario warehouse; expected fewer robots")
    return pts


OBSTACLE_SCENES = {
    "blocks": (blocks, "RVO2's Blocks: four groups cross to the opposite corners between four square obstacles"),
    "corridor": (corridor, "two teams swap ends through a corridor 0.8 m wide"),
    "doorway": (doorway, "a team passes through a 0.8 m gap in a wall"),
    "warehouse": (warehouse, "random starts and goals in the aisles of a grid of shelves"),
}
