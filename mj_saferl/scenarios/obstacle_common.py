"""What the obstacle scenarios share: team grids spaced for Assumption 2.4, clearance from obstacles, and
seeded rejection sampling of free points among them."""

from __future__ import annotations

import numpy as np

from ..config import ConfigError

GOAL_SPACING = 1.05  # x R: grid spacing of the teams (Assumption 2.4 with 5 % slack)
CLEARANCE = 0.3  # m beyond r_o: sampled starts and goals keep this far from every obstacle surface
# the Config values every obstacle scenario declares (Scenario.defaults; a preset, file or --set overrides them):
# every method steers along the roadmap (a reactive controller stops where a wall between it and its goal pushes
# as hard as the goal pulls), and the critic's obstacle term (10) acts within 0.3 m of a surface (docs/obstacles.md)
OBSTACLE_DEFAULTS = {"waypoints": "roadmap", "obstacle_detection_radius": 0.3}


def grid(n: int, cols: int, spacing: float) -> np.ndarray:
    """n points on a grid of `cols` columns (x) growing in rows (y), lower-left corner at the origin."""
    k = np.arange(n)
    return np.column_stack([(k % cols) * spacing, (k // cols) * spacing]).astype(float)


def sample_free(
    n: int,
    half: tuple[float, float],
    separation: float,
    obstacles,
    clearance: float,
    rng: np.random.Generator,
    what: str,
    scenario: str,
) -> np.ndarray:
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
            raise ConfigError(
                f"robots: could not place {n} {what} {separation:g} m apart among the obstacles of "
                f"scenario {scenario}; expected fewer robots"
            )
    return pts
