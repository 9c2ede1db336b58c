"""Robot dynamics f_i, g_i of (1), one row per robot; pure numpy.

Every function takes states ``z: (N, n)`` and returns ``f: (N, n)`` or ``g: (N, n, m)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np


@dataclass(frozen=True)
class Dynamics:
    """A control-affine model z' = f(z) + g(z) u  (1).

    name: registry key; n: state size; m: input size; input_names: what u's columns mean.
    """

    name: str
    n: int
    m: int
    input_names: tuple[str, ...]
    f: Callable[[np.ndarray], np.ndarray]
    g: Callable[[np.ndarray], np.ndarray]

    def state(self, positions: np.ndarray, headings: np.ndarray | None = None) -> np.ndarray:
        """Paper state z from positions (N, 2) metres and headings (N,) radians."""
        positions = np.asarray(positions, dtype=float)
        if self.n == 2:
            return positions.copy()
        if headings is None:
            raise ValueError(f"{self.name} state needs headings (N,), got None")
        th = np.asarray(headings, dtype=float)
        return np.column_stack([positions, np.cos(th), np.sin(th)])


def _integrator_f(z: np.ndarray) -> np.ndarray:
    return np.zeros_like(z)


def _integrator_g(z: np.ndarray) -> np.ndarray:
    return np.broadcast_to(np.eye(2), (z.shape[0], 2, 2))


def _unicycle_f(z: np.ndarray) -> np.ndarray:
    return np.zeros_like(z)


def _unicycle_g(z: np.ndarray) -> np.ndarray:
    # Section IV-B: [x' y' c' s']^T = [[c, s, 0, 0], [0, 0, -s, c]]^T [u1 u2]
    c, s = z[:, 2], z[:, 3]
    g = np.zeros((z.shape[0], 4, 2))
    g[:, 0, 0] = c
    g[:, 1, 0] = s
    g[:, 2, 1] = -s
    g[:, 3, 1] = c
    return g


INTEGRATOR = Dynamics("integrator", 2, 2, ("v_x", "v_y"), _integrator_f, _integrator_g)
UNICYCLE = Dynamics("unicycle", 4, 2, ("forward_speed", "turn_rate"), _unicycle_f, _unicycle_g)

DYNAMICS: dict[str, Dynamics] = {d.name: d for d in (INTEGRATOR, UNICYCLE)}


def get_dynamics(name: str) -> Dynamics:
    try:
        return DYNAMICS[name]
    except KeyError:
        raise ValueError(f"dynamics: got {name!r}, expected one of {sorted(DYNAMICS)}") from None
