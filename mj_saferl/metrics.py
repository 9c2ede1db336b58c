"""Pure functions of positions and recorded trajectories: distances, errors, arrivals."""
from __future__ import annotations

import numpy as np

from .potential import DENSE_LIMIT, triu_pairs


def min_pair_distance(positions: np.ndarray, active: np.ndarray | None = None) -> float:
    """Smallest centre distance over pairs of active robots (inf with fewer than two)."""
    p = positions if active is None else positions[active]
    n = len(p)
    if n < 2:
        return float("inf")
    if n <= DENSE_LIMIT:
        a, b = triu_pairs(n)
        dp = p[a] - p[b]
        return float(np.sqrt(np.min(np.einsum("ij,ij->i", dp, dp))))
    from scipy.spatial import cKDTree

    d, _ = cKDTree(p).query(p, k=2)
    return float(np.min(d[:, 1]))


def error_norms(zt: np.ndarray) -> np.ndarray:
    """||z~_i|| per robot, (N,)."""
    return np.sqrt(np.einsum("ij,ij->i", zt, zt))
