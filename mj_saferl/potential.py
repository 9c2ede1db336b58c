"""Repulsive potential (10), V_ii and its gradient, and the neighbour sets inside R; pure numpy.

Arrays: ``positions (N, 2)`` metres; pairs are index arrays ``(i, j)`` with i < j.
"""
from __future__ import annotations

import numpy as np

DENSE_LIMIT = 256  # below this many robots, all-pairs distances beat a KD-tree
_TRIU: dict[int, tuple[np.ndarray, np.ndarray]] = {}


def triu_pairs(n: int) -> tuple[np.ndarray, np.ndarray]:
    """All pairs (a, b), a < b, of n items; cached (read-only arrays)."""
    if n not in _TRIU:
        a, b = np.triu_indices(n, 1)
        a.flags.writeable = b.flags.writeable = False
        _TRIU[n] = (a, b)
    return _TRIU[n]


class PotentialUndefined(ValueError):
    """A pair is at centre distance <= r, where (10) is not defined (it would silently return 0)."""


def neighbour_pairs(positions: np.ndarray, R: float, active: np.ndarray | None = None):
    """Pairs (i, j), i < j, of active robots with ||p_i - p_j|| <= R, and their distances.

    Returns ``(i, j, d)`` as arrays of equal length. O(N^2) dense for small N, a KD-tree above
    ``DENSE_LIMIT``. Inactive robots (arrived, removed) are neither sensed nor sensing.
    """
    idx = np.arange(len(positions)) if active is None else np.flatnonzero(active)
    p = positions[idx]
    if len(idx) < 2:
        e = np.zeros(0, dtype=int)
        return e, e, np.zeros(0)
    if len(idx) <= DENSE_LIMIT:
        a, b = triu_pairs(len(idx))
        dp = p[a] - p[b]
        d = np.sqrt(np.einsum("ij,ij->i", dp, dp))
        keep = d <= R
        a, b, d = a[keep], b[keep], d[keep]
    else:
        from scipy.spatial import cKDTree

        ab = cKDTree(p).query_pairs(R, output_type="ndarray")
        a, b = ab[:, 0], ab[:, 1]
        d = np.linalg.norm(p[a] - p[b], axis=1)
    return idx[a], idx[b], d


def pair_potential(d: np.ndarray, R: float, r: float) -> np.ndarray:
    """V_ij of (10) at centre distances d (> r): (min{0, (d^2 - R^2)/(d^2 - r^2)})^2."""
    d = np.asarray(d, dtype=float)
    _check_defined(d, r)
    s = np.minimum(0.0, (d**2 - R**2) / (d**2 - r**2))  # (10)
    return s**2


def _check_defined(d: np.ndarray, r: float, i=None, j=None) -> None:
    bad = d <= r
    if np.any(bad):
        k = int(np.argmax(bad))
        who = f"robots {int(i[k])} and {int(j[k])}" if i is not None else f"pair {k}"
        raise PotentialUndefined(
            f"repulsive potential (10) undefined: {who} at centre distance {float(d[k]):.6g} <= r = {r:g}"
        )


def potential_and_gradient(positions: np.ndarray, R: float, r: float, active: np.ndarray | None = None,
                           pairs=None):
    """V_ii(p) = sum_j V_ij and dV_ii/dp_i for every robot.

    Returns ``(V (N,), grad (N, 2))``. Raises PotentialUndefined if any sensed pair is within r.
    ``pairs`` may pass a precomputed ``neighbour_pairs`` result.
    """
    N = len(positions)
    i, j, d = neighbour_pairs(positions, R, active) if pairs is None else pairs
    V = np.zeros(N)
    grad = np.zeros((N, 2))
    if len(i) == 0:
        return V, grad
    _check_defined(d, r, i, j)
    d2 = d**2
    s = np.minimum(0.0, (d2 - R**2) / (d2 - r**2))  # (10), before squaring
    v = s**2
    # dV_ij/dp_i = 2 s (R^2 - r^2)/(d^2 - r^2)^2 * 2 (p_i - p_j); dV_ij/dp_j is its negative
    coef = 4.0 * s * (R**2 - r**2) / (d2 - r**2) ** 2
    gij = coef[:, None] * (positions[i] - positions[j])
    # scatter-add over pairs, i-side then j-side: bincount adds in input order (the order of np.add.at,
    # so the sums are bit for bit the same) and is ~10x faster
    ij = np.concatenate([i, j])
    V = np.bincount(ij, np.concatenate([v, v]), N)
    grad[:, 0] = np.bincount(ij, np.concatenate([gij[:, 0], -gij[:, 0]]), N)
    grad[:, 1] = np.bincount(ij, np.concatenate([gij[:, 1], -gij[:, 1]]), N)
    return V, grad
