"""Continuous-time safety audit of a sampled trajectory (the arithmetic: ``kernel.audit_step``).

A per-sample distance check misses a pair that jumps across the unsafe disc between two samples
(the potential (10) is 0 again inside r: its min picks 0 when d < r makes both terms of the fraction
positive, so a pair that tunnels through r in one step feels no repulsion at all). The audit
here assumes every robot moves on the straight segment between consecutive samples (exact for
one physics step of a slide-joint robot to first order) and measures the closest approach of each
pair along those segments:

    d(t) = (p0 - q0) + t ((p1 - p0) - (q1 - q0)),   t in [0, 1]
    min_t ||d(t)|| = ||d0 + t* dv||,  t* = clip(-d0.dv / ||dv||^2, 0, 1)

A pair-step is a violation when its centre distance at the sample, or its swept distance, is <= r.

Arrays: ``positions (N, 2)`` metres, one row per robot; ``active (N,)`` bool.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..core import kernel
from ..core.potential import DENSE_LIMIT


class SafetyViolation(RuntimeError):
    """Two robots came within r of each other, or a robot within r_o of an obstacle's surface (kind
    "obstacle"; pair = (robot, obstacle index)), at a sample or between samples."""

    result: Any = None  # the recorded run up to the violation, when run_episode raised it

    def __init__(self, time: float, pair: tuple[int, int], distance: float, kind: str, r: float):
        self.time, self.pair, self.distance, self.kind, self.r = (
            float(time),
            (int(pair[0]), int(pair[1])),
            float(distance),
            kind,
            float(r),
        )
        if kind == "obstacle":
            super().__init__(
                f"safety violation at t = {self.time:.6g} s: robot {self.pair[0]} came "
                f"{self.distance:.6g} m from the surface of obstacle {self.pair[1]}, <= its r_o = "
                f"{self.r:g} (kind 'obstacle')"
            )
            return
        where = "at the sample" if kind == "centre" else "between samples (swept segments)"
        super().__init__(
            f"safety violation at t = {self.time:.6g} s: robots {self.pair[0]} and {self.pair[1]} "
            f"came {self.distance:.6g} m apart {where}, <= r = {self.r:g} (kind {kind!r})"
        )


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
    if np.isfinite(array).all():  # the per-step fast path
        return
    a = np.atleast_1d(np.asarray(array, dtype=float))
    rows2 = a.reshape(len(a), -1)
    rows = np.flatnonzero((~np.isfinite(rows2)).any(axis=1))
    i = int(rows[0])
    row = rows2[i]
    more = f" (and {len(rows) - 1} other robots)" if len(rows) > 1 else ""
    raise NonFiniteError(
        f"{name} of robot {i} became non-finite at t = {float(time):.6g} s: "
        f"{np.array2string(row, precision=4, threshold=8)}{more}"
    )


class Auditor:
    """Checks every physics step that no pair of active robots came within r, at or between samples.

    r, R: safety distance and detection radius (metres; R None = no cap). stop_on_violation: raise
    SafetyViolation at the first violation instead of recording it. dense_limit: above this many
    robots, candidate pairs come from a cell grid instead of all pairs.

    The arithmetic is ``kernel.audit_step``, what the episode loop runs every physics step. Pair
    selection on the grid: a pair's swept distance is at least its centre distance at the new sample
    minus the step's reach (twice the largest displacement), so the pairs within ``R + reach`` hold every
    violation and min_distance and min_swept_distance are exact whenever they are below R.
    """

    def __init__(
        self, r: float, R: float | None = None, stop_on_violation: bool = False, dense_limit: int = DENSE_LIMIT
    ):
        if not r > 0:
            raise ValueError(f"r: got {r!r}, expected > 0")
        self.r = float(r)
        self.R = None if R is None else float(R)
        self.stop_on_violation = bool(stop_on_violation)
        self.dense_limit = int(dense_limit)
        self._C = kernel.counters()
        self._ist, self._fst = self._C
        self._R = np.inf if self.R is None else float(self.R)
        self._ws = None
        self._nl = kernel.neighbour_list(0)

    def update(self, time: float, prev_positions, positions, active=None) -> int:
        """Audit the step prev_positions -> positions ending at ``time``; returns its violation count.

        prev_positions, positions: (N, 2) metres; active: (N,) bool (inactive robots left the scene).
        """
        p0 = np.ascontiguousarray(prev_positions, dtype=float)
        p1 = np.ascontiguousarray(positions, dtype=float)
        if p0.shape != p1.shape or p1.ndim != 2 or p1.shape[1] != 2:
            raise ValueError(f"positions: got shapes {p0.shape} and {p1.shape}, expected two equal (N, 2)")
        n = len(p1)
        act = np.ones(n, dtype=bool) if active is None else np.asarray(active, dtype=bool)
        if act.shape != (n,):
            raise ValueError(f"active: got shape {act.shape}, expected ({n},)")
        if self._ws is None or len(self._ws[0]) != n:
            self._ws, self._nl = kernel.workspace(n), kernel.neighbour_list(n)
        nbad, (self._ws, _), self._nl = kernel.audit_step(
            p0, p1, act, float(time), self.r, self._R, self._C, self._ws, n <= self.dense_limit, self._nl
        )
        if nbad and self.stop_on_violation:  # then this is the first violation
            fv = self._first()
            assert fv is not None
            raise SafetyViolation(time, fv["pair"], fv["distance"], fv["kind"], self.r)
        return int(nbad)

    def _first(self) -> dict | None:
        ist, fst = self._ist, self._fst
        if ist[kernel.FIRST_I] < 0:
            return None
        return {
            "time": float(fst[kernel.FIRST_T]),
            "pair": [int(ist[kernel.FIRST_I]), int(ist[kernel.FIRST_J])],
            "distance": float(fst[kernel.FIRST_D]),
            "kind": "centre" if ist[kernel.FIRST_KIND] == 0 else "swept",
        }

    def summary(self) -> dict:
        """min_distance (sampled centres), min_swept_distance, violations (pair-steps), first_violation."""
        ist, fst = self._ist, self._fst
        return {
            "min_distance": float(fst[kernel.MIN_DIST]),
            "min_swept_distance": float(fst[kernel.MIN_SWEPT]),
            "violations": int(ist[kernel.NVIOL]),
            "violating_steps": int(ist[kernel.NVSTEPS]),
            "audited_steps": int(ist[kernel.AUDITED]),
            "first_violation": self._first(),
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
