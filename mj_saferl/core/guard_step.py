"""The sampled-data safety guard's step, compiled (numba): the one implementation of its arithmetic.

The model, the bounds (A) and (B) and the distribution of each pair's constraint are derived in
:mod:`mj_saferl.safety.guard`, whose :class:`~mj_saferl.safety.guard.SafetyGuard` calls :func:`filter_step`
from Python (baselines, the environments' shield), while ``kernel.run`` calls it inside the episode loop (the
critic with the guard, ``critic+guard`` and ``critic-sat``), so that a guarded episode runs without returning
to Python every control step.

Per robot the filter solves min ||u - u_nom||^2 s.t. n_k.u >= c_k (its rows), ||u|| <= vmax exactly by the KKT
candidates of the 2-D QP (:func:`solve_disc`), or for the unicycle the interval of forward speeds
(:func:`solve_interval`); where the rows and the disc do not intersect it takes the control that maximises the
smallest slack (:func:`max_min_slack`, over the disc's inscribed polygon).
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import numpy as np

from . import obstacles as _ob
from .jit import compiled_only, njit, zeroed

# GuardParams.stats[...]: control steps filtered, steps with a changed robot, changed robot-steps, robot-steps a
# constraint changed (not only the speed bound), robot-steps whose rows and disc did not intersect
CALLS, MODIFIED_STEPS, MODIFIED, CONSTRAINED, INFEASIBLE = range(5)
SIDES = 64  # sides of the polygon inscribed in the speed disc of the infeasible fallback (a small LP)
PAIR_CAP = 2.0  # a pair's bound L_ij is capped at PAIR_CAP * vmax (both robots at full speed), an obstacle's at vmax


class GuardParams(NamedTuple):
    """The guard's constants (units: m, s) and its running totals (``stats``, ``max_change``, updated in place).
    Built by ``SafetyGuard`` (``mj_saferl.safety.guard``); ``off()`` for an episode without one."""

    on: bool
    unicycle: bool  # u = (forward speed, turn rate): the rows act on the forward speed along the heading
    R: float  # detection radius: the pairs and obstacles the guard sees
    D: float  # r + margin: the distance kept between robot centres
    margin: float  # kept beyond an obstacle's own safety distance too
    T: float  # control period (the command is held over it)
    tau: float  # servo lag m / kv
    b: float  # tau (1 - exp(-T / tau))
    gamma: float  # barrier decay of (B)
    vmax: float
    wmax: float  # turn-rate clip (inf: none)
    stats: np.ndarray  # int64 (5,): see CALLS ... INFEASIBLE
    max_change: np.ndarray  # (1,): the largest ||u_safe - u_nom|| so far


def off() -> GuardParams:
    """An inactive guard (what kernel.params uses without one)."""
    return GuardParams(False, False, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0, np.inf, np.zeros(5, np.int64), np.zeros(1))


@njit
def bound(x, w, D, T, b, tau, gamma, cap):
    """Lower bound L on the closing command s = n.(u_i - u_j) (or n.u_i at an obstacle) of a pair at distance x
    closing at w = n.(v_i - v_j): max of (A), whole period, and (B), the stopping point's barrier; at most cap."""
    cA = D - x - b * min(0.0, w)  # (A)
    LA = cA / (T - b) if cA <= 0 else np.inf
    LB = gamma * (D - x - tau * w) / T  # (B)
    return min(max(LA, LB), cap)


@njit
def max_min_slack(A, c, vmax):
    """u in the polygon inscribed in ||u|| <= vmax (SIDES sides) maximising min_k (A_k.u - c_k).

    An LP in (u, t): its optimum is a vertex where three of its constraints are active, i.e. a polygon vertex, a
    point of an edge where two slacks are equal, or a point inside where three are; every such candidate is
    evaluated (the first best is kept)."""
    m = len(c)
    ang = 2.0 * np.pi / SIDES
    vx = np.empty(SIDES + 1)
    vy = np.empty(SIDES + 1)
    for s in range(SIDES + 1):
        vx[s], vy[s] = vmax * math.cos(ang * s), vmax * math.sin(ang * s)
    h = vmax * math.cos(math.pi / SIDES)  # the edges' distance from the centre
    best, bx, by = -np.inf, 0.0, 0.0

    def consider(x, y, best, bx, by):
        for s in range(SIDES):  # inside the polygon (edge normals at the angles (s + 1/2) ang)
            a = ang * (s + 0.5)
            if math.cos(a) * x + math.sin(a) * y > h * (1.0 + 1e-12):
                return best, bx, by
        f = np.inf
        for k in range(m):
            f = min(f, A[k, 0] * x + A[k, 1] * y - c[k])
        if f > best:
            return f, x, y
        return best, bx, by

    for s in range(SIDES):
        best, bx, by = consider(vx[s], vy[s], best, bx, by)
    for k in range(m):
        for l in range(k + 1, m):
            g0, g1, e = A[k, 0] - A[l, 0], A[k, 1] - A[l, 1], c[k] - c[l]
            for s in range(SIDES):  # the line g.u = e across edge s
                ex, ey = vx[s + 1] - vx[s], vy[s + 1] - vy[s]
                den = g0 * ex + g1 * ey
                if abs(den) > 1e-15:
                    t = (e - g0 * vx[s] - g1 * vy[s]) / den
                    if 0.0 <= t <= 1.0:
                        best, bx, by = consider(vx[s] + t * ex, vy[s] + t * ey, best, bx, by)
            for q in range(l + 1, m):
                h0, h1, e2 = A[k, 0] - A[q, 0], A[k, 1] - A[q, 1], c[k] - c[q]
                det = g0 * h1 - g1 * h0
                if abs(det) > 1e-12:
                    best, bx, by = consider((e * h1 - e2 * g1) / det, (g0 * e2 - h0 * e) / det, best, bx, by)
    return bx, by


@njit
def solve_disc(ux, uy, A, c, vmax):
    """min ||u - u0||^2 s.t. A u >= c (rows unit normals), ||u|| <= vmax; exact for 2-D. Returns (ux, uy, feasible).

    KKT candidates of a strictly convex 2-D QP: u0, its radial projection on the circle, its foot on each line,
    every line-line and line-circle intersection; the nearest feasible one is the optimum. Infeasible: the disc
    point maximising the smallest slack (:func:`max_min_slack`)."""
    tol = 1e-9 * max(1.0, vmax)
    m = len(c)
    cc = np.empty(m)
    for k in range(m):
        cc[k] = min(c[k], vmax)  # a unit normal can ask at most vmax in the disc
    r2 = (vmax + tol) ** 2
    best, bx, by = np.inf, 0.0, 0.0

    def consider(x, y, best, bx, by):
        d = (x - ux) ** 2 + (y - uy) ** 2
        if d >= best or x * x + y * y > r2:
            return best, bx, by
        for k in range(m):
            if A[k, 0] * x + A[k, 1] * y - cc[k] < -tol:
                return best, bx, by
        return d, x, y

    best, bx, by = consider(ux, uy, best, bx, by)
    nu = math.hypot(ux, uy)
    if nu > 0:
        best, bx, by = consider(ux * vmax / nu, uy * vmax / nu, best, bx, by)
    for k in range(m):
        a0, a1, ck = A[k, 0], A[k, 1], cc[k]
        e = ck - (a0 * ux + a1 * uy)
        best, bx, by = consider(ux + e * a0, uy + e * a1, best, bx, by)  # foot on the line
        rad = math.sqrt(max(vmax * vmax - ck * ck, 0.0))  # line-circle vertices
        best, bx, by = consider(ck * a0 - rad * a1, ck * a1 + rad * a0, best, bx, by)
        best, bx, by = consider(ck * a0 + rad * a1, ck * a1 - rad * a0, best, bx, by)
    for k in range(m):
        a0, a1, ck = A[k, 0], A[k, 1], cc[k]
        for l in range(k + 1, m):
            b0, b1, cl = A[l, 0], A[l, 1], cc[l]
            det = a0 * b1 - a1 * b0
            if abs(det) > 1e-12:  # line-line vertex
                best, bx, by = consider((ck * b1 - cl * a1) / det, (a0 * cl - b0 * ck) / det, best, bx, by)
    if best < np.inf:
        return bx, by, True
    x, y = max_min_slack(A, cc, vmax)
    return x, y, False


@njit
def solve_interval(v0, alpha, c, vmax):
    """min (v - v0)^2 s.t. alpha_k v >= c_k, |v| <= vmax (the unicycle's forward speed). Returns (v, feasible);
    infeasible: the v in [-vmax, vmax] maximising the smallest slack."""
    tol = 1e-9 * max(1.0, vmax)
    m = len(c)
    cc = np.empty(m)
    lo, hi, zero_bad = -vmax, vmax, False
    for k in range(m):
        cc[k] = min(c[k], vmax)
        if alpha[k] > 1e-12:
            lo = max(lo, cc[k] / alpha[k])
        elif alpha[k] < -1e-12:
            hi = min(hi, cc[k] / alpha[k])
        elif cc[k] > tol:
            zero_bad = True
    if lo <= hi + tol and not zero_bad:
        return (min(max(v0, lo), hi) if lo <= hi else lo), True
    best, bv = -np.inf, 0.0
    for q in range(2 + m * m):  # the two ends, then every crossing of two slacks inside the interval
        if q < 2:
            v = -vmax if q == 0 else vmax
        else:
            k, l = divmod(q - 2, m)
            if l <= k or abs(alpha[k] - alpha[l]) <= 1e-12:
                continue
            v = (cc[k] - cc[l]) / (alpha[k] - alpha[l])
            if not -vmax <= v <= vmax:
                continue
        f = np.inf
        for j in range(m):
            f = min(f, alpha[j] * v - cc[j])
        if f > best:
            best, bv = f, v
    return bv, False


def _filter_for(unicycle: bool | None, obstacles: bool | None):
    """filter_step's implementation with G.unicycle and "O holds obstacles" as compile-time constants (None: read
    at run time): numba compiles only the branches they leave (the integrator's disc QP solve_disc and its fallback
    max_min_slack, or the unicycle's solve_interval; obstacles.sensed only with obstacles), the same arithmetic."""

    def filter_step(G, p, v, cs, active, u, pi, pj, pd, cnt, O):
        """Filter the commands u (N, 2) in place: the guard's step for one control period.

        p (N, 2) positions, v (N, 2) planar velocities (measured), cs (N, 2) cos, sin of the headings (unicycle),
        active (N,), candidate pairs pi, pj, pd[:cnt] (those within G.R are used), O: obstacles.Packed. Each robot
        takes half of every pair's bound n.(u_i - u_j) >= L_ij (kept apart by both) and the whole of an obstacle's.
        Updates G.stats / G.max_change; returns (modified, constrained, clipped, infeasible, pairs, obstacles,
        max_change) of this step."""
        N = p.shape[0]
        uni = G.unicycle if unicycle is None else unicycle
        vm, D, T, b, tau, gam = G.vmax, G.D, G.T, G.b, G.tau, G.gamma
        u0 = u.copy()
        planar = np.empty((N, 2))
        for i in range(N):  # the bounds first: speed (and turn rate), the nominal's projection on the disc
            if not active[i]:
                continue
            if uni:
                u[i, 0] = min(max(u[i, 0], -vm), vm)
                u[i, 1] = min(max(u[i, 1], -G.wmax), G.wmax)
                planar[i, 0], planar[i, 1] = u[i, 0] * cs[i, 0], u[i, 0] * cs[i, 1]
            else:
                sp = math.hypot(u[i, 0], u[i, 1])
                if sp > vm:
                    u[i, 0] *= vm / sp
                    u[i, 1] *= vm / sp
                planar[i, 0], planar[i, 1] = u[i, 0], u[i, 1]
        # rows (robot, normal, need): half of every pair within R for each of its robots, obstacles whole
        npairs = 0
        for k in range(cnt):
            if pd[k] <= G.R and active[pi[k]] and active[pj[k]]:
                npairs += 1
        if obstacles is None or obstacles:
            rob, obs, ox, on = _ob.sensed(
                p, active, G.R, O.kind, O.geo, O.safe, O.origin, O.h, O.gx, O.gy, O.start, O.items
            )
        else:  # none in O (the caller's compile-time knowledge): sensed would return these
            rob, obs, ox, on = np.empty(0, np.int64), np.empty(0, np.int64), np.empty(0), np.empty((0, 2))
        nrows = 2 * npairs + len(rob)
        start = zeroed(np.empty(N + 1, np.int64))
        for k in range(cnt):
            if pd[k] <= G.R and active[pi[k]] and active[pj[k]]:
                start[pi[k] + 1] += 1
                start[pj[k] + 1] += 1
        for q in range(len(rob)):
            start[rob[q] + 1] += 1
        for i in range(N):
            start[i + 1] += start[i]
        fill = start[:N].copy()
        nrm, need = np.empty((nrows, 2)), np.empty(nrows)
        for side in range(2):  # robot i's rows of its pairs as i (in pair order), then as j, then its obstacles
            for k in range(cnt):
                i, j, x = pi[k], pj[k], pd[k]
                if not (x <= G.R and active[i] and active[j]):
                    continue
                xs = max(x, 1e-12)
                nx, ny = (p[i, 0] - p[j, 0]) / xs, (p[i, 1] - p[j, 1]) / xs
                w = nx * (v[i, 0] - v[j, 0]) + ny * (v[i, 1] - v[j, 1])
                half = 0.5 * bound(x, w, D, T, b, tau, gam, PAIR_CAP * vm)
                r = i if side == 0 else j
                sgn = 1.0 if side == 0 else -1.0
                q = fill[r]
                nrm[q, 0], nrm[q, 1], need[q] = sgn * nx, sgn * ny, half
                fill[r] += 1
        for q in range(len(rob)):
            i = rob[q]
            w = on[q, 0] * v[i, 0] + on[q, 1] * v[i, 1]
            row = fill[i]
            nrm[row, 0], nrm[row, 1] = on[q, 0], on[q, 1]
            need[row] = bound(ox[q], w, O.safe[obs[q]] + G.margin, T, b, tau, gam, vm)
            fill[i] += 1
        tol = 1e-12 * max(1.0, vm)
        constrained = infeasible = modified = 0
        change_max = 0.0
        for i in range(N):
            s0, s1 = start[i], start[i + 1]
            violated = False
            for q in range(s0, s1):
                if nrm[q, 0] * planar[i, 0] + nrm[q, 1] * planar[i, 1] - need[q] < -tol:
                    violated = True
                    break
            if violated:
                A, c = nrm[s0:s1], need[s0:s1]
                if uni:
                    alpha = A[:, 0] * cs[i, 0] + A[:, 1] * cs[i, 1]
                    vf, ok = solve_interval(u[i, 0], alpha, c, vm)
                    u[i, 0] = vf
                else:
                    u[i, 0], u[i, 1], ok = solve_disc(u0[i, 0], u0[i, 1], A, c, vm)
                infeasible += not ok
            ch = math.hypot(u[i, 0] - u0[i, 0], u[i, 1] - u0[i, 1])
            if ch > 0:
                modified += 1
                constrained += violated
            change_max = max(change_max, ch)
        st = G.stats
        st[CALLS] += 1
        st[MODIFIED_STEPS] += modified > 0
        st[MODIFIED] += modified
        st[CONSTRAINED] += constrained
        st[INFEASIBLE] += infeasible
        G.max_change[0] = max(G.max_change[0], change_max)
        return modified, constrained, modified - constrained, infeasible, npairs, len(rob), change_max

    return filter_step


filter_step = njit(_filter_for(None, None))


@functools.lru_cache(maxsize=None)
def filter_step_for(unicycle: bool | None, obstacles: bool | None):
    """filter_step for compiled callers that know G.unicycle and whether O holds obstacles when they are compiled
    (kernel._guard_step, per Params variant; None: not known), compiled in them (jit.compiled_only); e.g. the
    default integrator episode does not compile the unicycle's or the obstacles' part (docs/performance.md)."""
    return compiled_only(_filter_for(unicycle, obstacles))
