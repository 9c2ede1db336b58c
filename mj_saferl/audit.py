"""Continuous-time safety audit of a sampled trajectory; pure numpy.

A per-sample distance check misses a pair that jumps across the unsafe disc between two samples
(DESIGN.md: the potential (10) is 0 again inside r, so a tunnelling pair feels nothing). The audit
here assumes every robot moves on the straight segment between consecutive samples (exact for
one physics step of a slide-joint robot to first order) and measures the closest approach of each
pair along those segments:

    d(t) = (p0 - q0) + t ((p1 - p0) - (q1 - q0)),   t in [0, 1]
    min_t ||d(t)|| = ||d0 + t* dv||,  t* = clip(-d0.dv / ||dv||^2, 0, 1)

A pair-step is a violation when its centre distance at the sample, or its swept distance, is <= r.

Arrays: ``positions (N, 2)`` metres, one row per robot; ``active (N,)`` bool.
"""
from __future__ import annotations

import numpy as np

from .potential import DENSE_LIMIT, triu_pairs



class SafetyViolation(RuntimeError):
    """Two robots came within r of each other (at a sample, or between samples)."""

    def __init__(self, time: float, pair: tuple[int, int], distance: float, kind: str, r: float):
        self.time, self.pair, self.distance, self.kind, self.r = float(time), (int(pair[0]), int(pair[1])), \
            float(distance), kind, float(r)
        where = "at the sample" if kind == "centre" else "between samples (swept segments)"
        super().__init__(f"safety violation at t = {self.time:.6g} s: robots {self.pair[0]} and {self.pair[1]} "
                         f"came {self.distance:.6g} m apart {where}, <= r = {self.r:g} (kind {kind!r})")


class NonFiniteError(FloatingPointError):
    """A state, control or weight became NaN or infinite."""


def swept_min_distance(p0, p1, q0, q1, return_t: bool = False):
    """Closest approach of robots moving p0 -> p1 and q0 -> q1 on straight segments over t in [0, 1].

    p0, p1, q0, q1: (..., 2) metres (any matching leading shape: one pair, or (P, 2) for P pairs).
    Returns the distances (...,), and with ``return_t`` also the time t* in [0, 1] of closest approach.
    """
    p0, p1, q0, q1 = (np.asarray(a, dtype=float) for a in (p0, p1, q0, q1))
    d0 = p0 - q0
    dv = (p1 - p0) - (q1 - q0)
    vv = np.einsum("...k,...k->...", dv, dv)
    dd = np.einsum("...k,...k->...", d0, dv)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(vv > 0, -dd / np.where(vv > 0, vv, 1.0), 0.0)
    t = np.clip(t, 0.0, 1.0)
    c = d0 + t[..., None] * dv
    d = np.sqrt(np.einsum("...k,...k->...", c, c))
    return (d, t) if return_t else d


def check_finite(name: str, array, time: float) -> None:
    """Raise NonFiniteError naming the quantity, the first robot (row) and time if ``array`` has NaN/inf.

    name: what it is ("state", "control", "weights", ...); array: (N, ...) one row per robot.
    """
    if np.isfinite(array).all():   # the per-step fast path
        return
    a = np.atleast_1d(np.asarray(array, dtype=float))
    rows2 = a.reshape(len(a), -1)
    rows = np.flatnonzero((~np.isfinite(rows2)).any(axis=1))
    i = int(rows[0])
    row = rows2[i]
    more = f" (and {len(rows) - 1} other robots)" if len(rows) > 1 else ""
    raise NonFiniteError(f"{name} of robot {i} became non-finite at t = {float(time):.6g} s: "
                         f"{np.array2string(row, precision=4, threshold=8)}{more}")


class Auditor:
    """Checks every physics step that no pair of active robots came within r, at or between samples.

    r, R: safety distance and detection radius (metres). stop_on_violation: raise SafetyViolation at
    the first violation instead of recording it. dense_limit: above this many active robots, pairs
    come from a KD-tree radius query instead of all pairs.

    Pair selection: a pair whose segments come within r must be within ``r + 2 * max displacement``
    at the new sample (each robot moved at most max displacement). To keep min_swept_distance exact
    too, the KD-tree query radius is ``max(r, d_nn) + 2 * max displacement`` where d_nn is the
    smallest nearest-neighbour centre distance of the step (the query always contains the closest pair).
    """

    def __init__(self, r: float, R: float | None = None, stop_on_violation: bool = False,
                 dense_limit: int = DENSE_LIMIT):
        if not r > 0:
            raise ValueError(f"r: got {r!r}, expected > 0")
        self.r = float(r)
        self.R = None if R is None else float(R)
        self.stop_on_violation = bool(stop_on_violation)
        self.dense_limit = int(dense_limit)
        self.min_distance = float("inf")
        self.min_swept_distance = float("inf")
        self.violations = 0
        self.violating_steps = 0
        self.steps = 0
        self.first_violation: dict | None = None

    def _pairs(self, p0: np.ndarray, p1: np.ndarray, reach: float):
        """Candidate pairs (a, b) (indices into the active subset) and their centre distances at p1.

        Above dense_limit, a KD-tree radius query returns only the pairs that can matter: closer than
        max(r, running min distance) + reach (the running min swept distance is <= the running min
        distance; the first step, with no running minimum yet, uses the smallest nearest-neighbour
        distance). Pairs further apart change neither minimum nor the violation count, so the results
        are those of the all-pairs check."""
        n = len(p1)
        if n <= self.dense_limit:
            a, b = triu_pairs(n)
            d1 = p1[a] - p1[b]
            return a, b, np.sqrt(np.einsum("ij,ij->i", d1, d1))
        from scipy.spatial import cKDTree

        tree = cKDTree(p1)
        bound = self.min_distance
        if not np.isfinite(bound):
            dnn, _ = tree.query(p1, k=2)
            bound = float(np.min(dnn[:, 1]))
        ab = tree.query_pairs(max(self.r, bound) + reach + 1e-12, output_type="ndarray")
        a, b = ab[:, 0], ab[:, 1]
        d1 = p1[a] - p1[b]
        return a, b, np.sqrt(np.einsum("ij,ij->i", d1, d1))

    def update(self, time: float, prev_positions, positions, active=None) -> int:
        """Audit the step prev_positions -> positions ending at ``time``; returns its violation count.

        prev_positions, positions: (N, 2) metres; active: (N,) bool (inactive robots left the scene).
        """
        p0 = np.asarray(prev_positions, dtype=float)
        p1 = np.asarray(positions, dtype=float)
        if p0.shape != p1.shape or p1.ndim != 2 or p1.shape[1] != 2:
            raise ValueError(f"positions: got shapes {p0.shape} and {p1.shape}, expected two equal (N, 2)")
        first = self.steps == 0
        self.steps += 1
        if active is None or np.all(active):
            idx = None
            q0, q1 = p0, p1
        else:
            active = np.asarray(active, dtype=bool)
            if active.shape != (len(p1),):
                raise ValueError(f"active: got shape {active.shape}, expected ({len(p1)},)")
            idx = np.flatnonzero(active)
            q0, q1 = p0[idx], p1[idx]
        if len(q1) < 2:
            return 0
        disp = q1 - q0
        reach = 2.0 * float(np.sqrt(np.max(np.einsum("ij,ij->i", disp, disp))))  # bound on relative motion
        if first:  # the step's start is a sample too
            a0, b0, dc0 = self._pairs(q1, q0, reach)
            if len(dc0):
                self.min_distance = min(self.min_distance, float(np.min(dc0)))
        a, b, dc = self._pairs(q0, q1, reach)
        if len(a) == 0:
            return 0   # (KD-tree path) no pair can lower the running minima or violate
        dcmin = float(np.min(dc))
        self.min_distance = min(self.min_distance, dcmin)
        # swept distance >= centre distance at the end - reach: skip pairs that cannot matter
        thresh = max(self.r, min(self.min_swept_distance, dcmin))
        if dcmin - reach > thresh:
            return 0
        keep = dc - reach <= thresh
        a, b, dc = a[keep], b[keep], dc[keep]
        d1 = q1[a] - q1[b]
        d0 = q0[a] - q0[b]
        dv = d1 - d0
        vv = np.einsum("ij,ij->i", dv, dv)
        dd = np.einsum("ij,ij->i", d0, dv)
        t = np.clip(np.divide(-dd, vv, out=np.zeros_like(vv), where=vv > 0), 0.0, 1.0)
        c = d0 + t[:, None] * dv
        ds = np.minimum(np.sqrt(np.einsum("ij,ij->i", c, c)), dc)  # the segment's end is the sample
        self.min_swept_distance = min(self.min_swept_distance, float(np.min(ds)))
        bad = ds <= self.r
        nbad = int(np.count_nonzero(bad))
        if nbad:
            self.violations += nbad
            self.violating_steps += 1
            k = int(np.argmin(np.where(bad, ds, np.inf)))
            i, j = (int(a[k]), int(b[k])) if idx is None else (int(idx[a[k]]), int(idx[b[k]]))
            i, j = min(i, j), max(i, j)
            kind = "centre" if dc[k] <= self.r else "swept"
            if self.first_violation is None:
                self.first_violation = {"time": float(time), "pair": [i, j], "distance": float(ds[k]), "kind": kind}
            if self.stop_on_violation:
                raise SafetyViolation(time, (i, j), float(ds[k]), kind, self.r)
        return nbad

    def summary(self) -> dict:
        """min_distance (sampled centres), min_swept_distance, violations (pair-steps), first_violation."""
        return {
            "min_distance": self.min_distance,
            "min_swept_distance": self.min_swept_distance,
            "violations": self.violations,
            "violating_steps": self.violating_steps,
            "audited_steps": self.steps,
            "first_violation": None if self.first_violation is None else dict(self.first_violation),
        }


def audit_trajectory(positions, r: float, active=None, time=None) -> dict:
    """Audit a recorded trajectory ``positions (T, N, 2)`` (optionally ``active (T, N)``, ``time (T,)``).

    Straight segments between logged samples: coarser than the per-physics-step audit of the
    episode loop, so use it on logs recorded at the physics rate for a faithful result.
    """
    P = np.asarray(positions, dtype=float)
    if P.ndim != 3 or P.shape[2] != 2:
        raise ValueError(f"positions: got shape {P.shape}, expected (T, N, 2)")
    aud = Auditor(r)
    tt = np.arange(len(P), dtype=float) if time is None else np.asarray(time, dtype=float)
    A = None if active is None else np.asarray(active, dtype=bool)
    for k in range(1, len(P)):
        act = None if A is None else A[k - 1] & A[k]
        aud.update(tt[k], P[k - 1], P[k], act)
    return aud.summary()
