"""Repulsive potential (10), V_ii and its gradient, and the neighbour sets inside R.

NumPy-facing API over the compiled kernel (``mj_saferl.kernel``), which the episode loop runs.
Arrays: ``positions (N, 2)`` metres; pairs are index arrays ``(i, j)`` with i < j.
"""

from __future__ import annotations

import numpy as np

from . import kernel

DENSE_LIMIT = kernel.DENSE_MAX  # up to this many robots all pairs, above it the cell grid


class PotentialUndefined(ValueError):
    """A pair is at centre distance <= r, where (10) is not defined (it would silently return 0)."""


def neighbour_pairs(positions: np.ndarray, R: float, active: np.ndarray | None = None, dense: bool | None = None):
    """Pairs (i, j), i < j, of active robots with ||p_i - p_j|| <= R, and their distances.

    Returns ``(i, j, d)`` as arrays of equal length. All pairs up to ``DENSE_LIMIT`` robots (or with
    ``dense=True``), else a uniform cell grid (O(N)): ``kernel.pairs_within``, what the episode loop uses.
    Inactive robots (arrived, removed) are neither sensed nor sensing.
    """
    p = np.ascontiguousarray(positions, dtype=float)
    act = np.ones(len(p), dtype=bool) if active is None else np.asarray(active, dtype=bool)
    if dense is None:
        dense = len(p) <= DENSE_LIMIT
    (_, i, j, d), cnt = kernel.pairs_within(p, act, float(R), bool(dense), kernel.workspace(len(p)))
    return i[:cnt].copy(), j[:cnt].copy(), d[:cnt].copy()


def pair_potential(d: np.ndarray, R: float, r: float) -> np.ndarray:
    """V_ij of (10) at centre distances d (> r): (min{0, (d^2 - R^2)/(d^2 - r^2)})^2."""
    d = np.asarray(d, dtype=float)
    _check_defined(d, r)
    # the kernel's (10) (kernel.potential_gradient, the only copy): pair k as robots 2k, 2k + 1 at distance d_k
    flat = d.reshape(-1)
    M = len(flat)
    p = np.zeros((2 * M, 2))
    p[1::2, 0] = flat
    i, j = np.arange(0, 2 * M, 2, dtype=np.int64), np.arange(1, 2 * M, 2, dtype=np.int64)
    V, grad = np.zeros(2 * M), np.zeros((2 * M, 2))
    kernel.potential_gradient(p, np.ones(2 * M, dtype=bool), i, j, flat.copy(), M, float(R), float(r), V, grad)
    return V[0::2].reshape(d.shape)


def undefined_error(ist, fst, r: float) -> PotentialUndefined:
    """The error for a kernel status UNDEFINED: the pair (or robot and obstacle) it left in ist / fst."""
    if int(ist[kernel.FIRST_J]) < 0:
        k = -1 - int(ist[kernel.FIRST_J])
        return PotentialUndefined(
            f"repulsive potential (10) undefined: robot {int(ist[kernel.FIRST_I])} at surface "
            f"distance {float(fst[kernel.BAD_D]):.6g} from obstacle {k}, "
            "within its safety distance r_o"
        )
    return PotentialUndefined(
        f"repulsive potential (10) undefined: robots {int(ist[kernel.FIRST_I])} and "
        f"{int(ist[kernel.FIRST_J])} at centre distance {float(fst[kernel.BAD_D]):.6g} "
        f"<= r = {r:g}"
    )


def _check_defined(d: np.ndarray, r: float, i=None, j=None) -> None:
    bad = d <= r
    if np.any(bad):
        k = int(np.argmax(bad))
        who = f"robots {int(i[k])} and {int(j[k])}" if i is not None else f"pair {k}"
        raise PotentialUndefined(
            f"repulsive potential (10) undefined: {who} at centre distance {float(d[k]):.6g} <= r = {r:g}"
        )


def potential_and_gradient(positions: np.ndarray, R: float, r: float, active: np.ndarray | None = None, pairs=None):
    """V_ii(p) = sum_j V_ij and dV_ii/dp_i for every robot (``kernel.potential_gradient``).

    Returns ``(V (N,), grad (N, 2))``. Raises PotentialUndefined if any sensed pair is within r.
    ``pairs`` may pass a precomputed ``neighbour_pairs`` result.
    """
    p = np.ascontiguousarray(positions, dtype=float)
    i, j, d = neighbour_pairs(p, R, active) if pairs is None else pairs
    i, j, d = (np.ascontiguousarray(x, dtype=t) for x, t in ((i, np.int64), (j, np.int64), (d, float)))
    V, grad = np.zeros(len(p)), np.zeros((len(p), 2))
    act = np.ones(len(p), dtype=bool) if active is None else np.asarray(active, dtype=bool)
    k = kernel.potential_gradient(p, act, i, j, d, len(i), float(R), float(r), V, grad)
    if k >= 0:
        _check_defined(d[k : k + 1], r, i[k : k + 1], j[k : k + 1])
    return V, grad
