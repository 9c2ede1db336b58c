"""A distributed sampled-data safety layer (a discrete-time barrier filter); pure numpy.

The paper's guarantee (Theorem 3.1) is for continuous time. Here controls are held for a control
period T (zero-order hold) and reach the robot through a first-order velocity servo (MuJoCo's
``<velocity>`` actuator on a body of mass m: time constant tau = m / kv), so between two samples a
fast pair can cross the unsafe disc unseen. ``SafetyGuard.filter`` changes the nominal control as
little as possible so that every pair stays outside r + margin for the WHOLE period, not only at
the samples.

Model (per robot, planar velocity v, command u held over [0, T]; a = exp(-T/tau), b = tau (1 - a)):

    v(t) = u + (v0 - u) e^{-t/tau}
    p(t) = p0 + beta(t) v0 + (t - beta(t)) u,   beta(t) = tau (1 - e^{-t/tau})  in [0, b]
    v(T) = a v0 + (1 - a) u,   p(T) = p0 + b v0 + (T - b) u

and the "stopping point" q = p + tau v (where the robot would come to rest if commanded 0) is an
exact single integrator: q(T) = q0 + T u.

Pair constraint (i, j): n = (p_i - p_j) / ||p_i - p_j||, x = ||p_i - p_j||, w = n.(v_i - v_j),
s = n.(u_i - u_j), D = r + margin. For any fixed unit n, ||p_ij(t)|| >= n.p_ij(t), and both
beta(t) and t - beta(t) are non-negative and increasing, so

    (A) whole period:   x + b min(0, w) + (T - b) min(0, s) >= D    =>  ||p_ij(t)|| >= D on [0, T]
    (B) stopping point: T s >= gamma (D - x - tau w)                 (discrete-time barrier on
        h = n.q_ij - D: h_{k+1} >= (1 - gamma) h_k, 0 < gamma <= 1)

Both are lower bounds on s: s >= L_ij = max(L_A, L_B), with L_A = (D - x - b min(0, w)) / (T - b)
when D - x - b min(0, w) <= 0 (else the pair is already committed to enter D: L_A = +inf, push
apart as hard as possible). (B) at step k makes (A) feasible at step k + 1 (b <= tau).

Distribution (each robot takes half): robot i enforces n_ij.u_i >= L_ij / 2 for every neighbour j
within R, robot j enforces n_ji.u_j >= L_ij / 2; together n.(u_i - u_j) >= L_ij. Robot i then solves

    min ||u_i - u_i^nom||^2   s.t.  n_ij.u_i >= L_ij / 2  (j in N_i),   ||u_i|| <= vmax

exactly by enumerating the KKT candidates of a 2-D convex QP (the nominal, the projections on each
line and on the circle, line-line and line-circle vertices). If the half-planes and the disc do not
intersect (crowded, or already committed), it takes the control in the disc that maximises the
smallest slack (a small LP). It uses only p_j, v_j of neighbours within R (sensed or communicated),
so robots outside R never change robot i's output.

Unicycle: the planar velocity is u_fwd h_i (h_i the heading unit vector), so each half-constraint
becomes (n_ij.h_i) u_fwd >= L_ij / 2: an interval of forward speed, intersected with
|u_fwd| <= vmax; the turn rate is only clipped to turn_rate_max. Heading drift during a period
(|dtheta| <= turn_rate_max T) is covered by an extra margin 2 vmax turn_rate_max T (T / 2 + tau).
The unicycle does not satisfy Assumption 3.2 (a robot facing across n cannot help), so for it the
filter is best effort.

Obstacles (static, convex): for robot i and a sensed obstacle with signed surface distance x, outward
normal n at the closest surface point and w = n.v_i, the supporting line at that point keeps the whole
obstacle on its far side, so the distance to the obstacle is at least n.(p_i(t) - q) = x + n.(p_i(t) - p_i(0)):
the same bounds (A) and (B) hold with D = r_o + margin and s = n.u_i. The obstacle does not move, so
robot i takes the whole constraint n.u_i >= L_io (no halving).

Margin: covers what the model leaves out: MuJoCo's discrete integration of the servo (a transient
of at most about vmax * timestep per robot), the rotation of n between samples, and the heading
drift of unicycles. Default: 0.1 r + 2 vmax timestep (+ the unicycle term).
"""

from __future__ import annotations

import math

import numpy as np

from ..core.potential import neighbour_pairs

GUARD_DYNAMICS = ("integrator", "unicycle")


def servo_lag(mass: float, kv: float) -> float:
    """Time constant tau = m / kv (seconds) of a first-order velocity servo (MuJoCo ``<velocity kv>``)."""
    return float(mass) / float(kv)


def default_margin(
    r: float,
    vmax: float,
    timestep: float | None = None,
    control_period: float = 0.0,
    servo_lag: float = 0.0,
    turn_rate_max: float | None = None,
) -> float:
    """0.1 r + 2 vmax timestep (+ 2 vmax turn_rate_max T (T / 2 + tau) for unicycles), metres."""
    m = 0.1 * r + 2.0 * vmax * (timestep or 0.0)
    if turn_rate_max:
        m += 2.0 * vmax * turn_rate_max * control_period * (control_period / 2.0 + servo_lag)
    return m


def check_step_size(
    r: float,
    R: float,
    control_period: float,
    servo_lag: float,
    vmax: float | None,
    margin: float | None = None,
    timestep: float | None = None,
    turn_rate_max: float | None = None,
    fraction: float = 0.5,
) -> str | None:
    """Config-load rule: None if a guard with these numbers can keep pairs apart, else a one-line reason.

    A pair unsensed at one sample (x > R) can, by the next sample, have its stopping point
    2 vmax (T + tau) closer; the guard first sees it then, so that must stay well inside R - r - margin
    (below ``fraction`` of it). The servo lag enters the same budget (it is modelled, not neglected);
    the margin must cover the physics integration of the servo (2 vmax timestep); a unicycle's heading
    may turn at most 0.5 rad in a period for the drift term to hold.
    """
    if vmax is None or not (isinstance(vmax, (int, float)) and math.isfinite(vmax) and vmax > 0):
        return f"vmax: got {vmax!r}, expected a finite speed bound > 0 m/s (the guard needs one)"
    T, tau = float(control_period), float(servo_lag)
    if not T > 0:
        return f"control_period: got {T!r}, expected > 0 s"
    if tau < 0:
        return f"servo_lag: got {tau!r}, expected >= 0 s"
    if margin is None:
        margin = default_margin(r, vmax, timestep, T, tau, turn_rate_max)
    if margin < 0:
        return f"margin: got {margin!r}, expected >= 0 m"
    room = R - r - margin
    if room <= 0:
        return f"margin: r + margin = {r:g} + {margin:.4g} m is not below R = {R:g} m"
    reach = 2.0 * vmax * (T + tau)
    if reach > fraction * room:
        return (
            f"step too large: relative motion per control period plus servo stopping distance "
            f"2*vmax*(control_period + servo_lag) = 2*{vmax:g}*({T:g} + {tau:g}) = {reach:.4g} m exceeds "
            f"{fraction:g}*(R - r - margin) = {fraction:g}*({R:g} - {r:g} - {margin:.4g}) = "
            f"{fraction * room:.4g} m; "
            f"lower vmax or control_period, or raise detection_radius"
        )
    if timestep is not None and margin < 2.0 * vmax * timestep:
        return (
            f"margin: got {margin:.4g} m, below the servo integration error 2*vmax*timestep = "
            f"2*{vmax:g}*{timestep:g} = {2 * vmax * timestep:.4g} m"
        )
    if turn_rate_max is not None and turn_rate_max * T > 0.5:
        return (
            f"turn_rate_max: heading change per control period turn_rate_max*control_period = "
            f"{turn_rate_max:g}*{T:g} = {turn_rate_max * T:.4g} rad exceeds 0.5 rad"
        )
    return None


# -- per-robot solvers --------------------------------------------------------------------------


def _max_min_slack(A: np.ndarray, c: np.ndarray, vmax: float, sides: int = 64) -> np.ndarray:
    """u in the disc ||u|| <= vmax (inscribed polygon) maximising min_k (A_k.u - c_k): a small LP."""
    from scipy.optimize import linprog

    ang = 2 * np.pi * (np.arange(sides) + 0.5) / sides
    E = np.column_stack([np.cos(ang), np.sin(ang)])
    m = len(c)
    A_ub = np.vstack([np.column_stack([-A, np.ones(m)]), np.column_stack([E, np.zeros(sides)])])
    b_ub = np.concatenate([-c, np.full(sides, vmax * math.cos(math.pi / sides))])
    res = linprog([0.0, 0.0, -1.0], A_ub=A_ub, b_ub=b_ub, bounds=[(None, None)] * 3, method="highs")
    if res.status != 0:  # cannot happen for a bounded polygon; keep a safe answer anyway
        return vmax * A[int(np.argmax(c))]
    return res.x[:2]


def solve_disc_qp(u0: np.ndarray, A: np.ndarray, c: np.ndarray, vmax: float):
    """min ||u - u0||^2 s.t. A u >= c (rows unit normals), ||u|| <= vmax; exact for 2-D.

    KKT candidates of a strictly convex 2-D QP: u0, its radial projection on the circle, its foot on
    each line, every line-line and line-circle intersection; the nearest feasible one is the optimum.
    Plain floats (a robot has few neighbours; numpy's per-call overhead would dominate).
    Returns (u, feasible). Infeasible: the disc point maximising the smallest slack.
    """
    ux, uy = float(u0[0]), float(u0[1])
    tol = 1e-9 * max(1.0, vmax)
    rows = [
        (float(a0), float(a1), min(float(ck), vmax))  # a unit normal can ask at most vmax in the disc
        for (a0, a1), ck in zip(np.asarray(A, dtype=float), np.asarray(c, dtype=float))
    ]
    cands = [(ux, uy)]
    nu = math.hypot(ux, uy)
    if nu > 0:
        cands.append((ux * vmax / nu, uy * vmax / nu))
    for a0, a1, ck in rows:
        e = ck - (a0 * ux + a1 * uy)
        cands.append((ux + e * a0, uy + e * a1))  # foot on the line
        rad = math.sqrt(max(vmax * vmax - ck * ck, 0.0))  # line-circle vertices
        cands.append((ck * a0 - rad * a1, ck * a1 + rad * a0))
        cands.append((ck * a0 + rad * a1, ck * a1 - rad * a0))
    m = len(rows)
    for k in range(m):
        a0, a1, ck = rows[k]
        for l in range(k + 1, m):
            b0, b1, cl = rows[l]
            det = a0 * b1 - a1 * b0
            if abs(det) > 1e-12:  # line-line vertex
                cands.append(((ck * b1 - cl * a1) / det, (a0 * cl - b0 * ck) / det))
    cands.sort(key=lambda q: (q[0] - ux) ** 2 + (q[1] - uy) ** 2)
    r2 = (vmax + tol) ** 2
    for x, y in cands:
        if x * x + y * y <= r2 and all(a0 * x + a1 * y - ck >= -tol for a0, a1, ck in rows):
            return np.array([x, y]), True
    return _max_min_slack(np.asarray(A, dtype=float), np.minimum(np.asarray(c, dtype=float), vmax), vmax), False


def solve_speed_interval(v0: float, alpha: np.ndarray, c: np.ndarray, vmax: float):
    """min (v - v0)^2 s.t. alpha_k v >= c_k, |v| <= vmax (the unicycle's forward speed). Returns (v, feasible)."""
    tol = 1e-9 * max(1.0, vmax)
    c = np.minimum(c, vmax)
    lo, hi = -vmax, vmax
    pos, neg, zero = alpha > 1e-12, alpha < -1e-12, np.abs(alpha) <= 1e-12
    if pos.any():
        lo = max(lo, float(np.max(c[pos] / alpha[pos])))
    if neg.any():
        hi = min(hi, float(np.min(c[neg] / alpha[neg])))
    if lo <= hi + tol and not np.any(c[zero] > tol):
        return (float(np.clip(v0, lo, hi)) if lo <= hi else lo), True
    cand = [-vmax, vmax]
    m = len(c)
    for k in range(m):
        for l in range(k + 1, m):
            if abs(alpha[k] - alpha[l]) > 1e-12:
                v = (c[k] - c[l]) / (alpha[k] - alpha[l])
                if -vmax <= v <= vmax:
                    cand.append(v)
    cands = np.asarray(cand)
    slack = np.min(alpha[None, :] * cands[:, None] - c[None, :], axis=1)
    return float(cands[int(np.argmax(slack))]), False


# -- the guard ----------------------------------------------------------------------------------


class SafetyGuard:
    """Distributed sampled-data barrier filter for N robots of one dynamics.

    r, R: safety distance and detection radius (metres); control_period: T, seconds the command is
    held; servo_lag: tau = m / kv seconds (0: ideal velocity source); vmax: speed bound m/s (every
    output has ||u|| <= vmax, or |u_fwd| <= vmax); margin: extra distance kept beyond r (default
    :func:`default_margin`); gamma in (0, 1]: barrier decay of (B) (1 = most permissive);
    dynamics: "integrator" (u = planar velocity) or "unicycle" (u = [forward speed, turn rate]);
    turn_rate_max: clip of the unicycle turn rate (rad/s); timestep: physics step, for the margin.

    Velocities of the robots are taken from ``filter(..., velocities=)`` when given (measured planar
    velocities, (N, 2) m/s); otherwise they are predicted by the exact servo model from the guard's
    own past outputs (robots assumed at rest when the guard starts; :meth:`reset` restarts it).
    """

    def __init__(
        self,
        r: float,
        R: float,
        control_period: float,
        servo_lag: float,
        vmax: float,
        margin: float | None = None,
        gamma: float = 0.5,
        dynamics: str = "integrator",
        turn_rate_max: float | None = None,
        timestep: float | None = None,
        obstacles=None,
    ):
        if dynamics not in GUARD_DYNAMICS:
            raise ValueError(f"dynamics: got {dynamics!r}, expected one of {GUARD_DYNAMICS}")
        if not 0 < gamma <= 1:
            raise ValueError(f"gamma: got {gamma!r}, expected 0 < gamma <= 1")
        if not (r > 0 and R > r):
            raise ValueError(f"r, R: got r = {r!r}, R = {R!r}, expected R > r > 0")
        if not (vmax is not None and math.isfinite(vmax) and vmax > 0):
            raise ValueError(f"vmax: got {vmax!r}, expected a finite speed > 0 m/s")
        if not control_period > 0 or servo_lag < 0:
            raise ValueError(f"control_period, servo_lag: got {control_period!r}, {servo_lag!r}, expected > 0, >= 0")
        self.r, self.R, self.T, self.tau = float(r), float(R), float(control_period), float(servo_lag)
        self.vmax, self.gamma, self.dynamics = float(vmax), float(gamma), dynamics
        self.turn_rate_max = None if turn_rate_max is None else float(turn_rate_max)
        self.margin = float(
            default_margin(
                r, vmax, timestep, control_period, servo_lag, turn_rate_max if dynamics == "unicycle" else None
            )
            if margin is None
            else margin
        )
        self.D = self.r + self.margin
        self.a = math.exp(-self.T / self.tau) if self.tau > 0 else 0.0
        self.b = self.tau * (1.0 - self.a)
        self._v: np.ndarray | None = None
        self.obstacles = obstacles if obstacles is not None and len(obstacles.kind) else None  # obstacles.Packed
        self.stats = {
            "calls": 0,
            "modified_steps": 0,
            "modified": 0,
            "constrained": 0,
            "infeasible": 0,
            "max_change": 0.0,
        }

    def reset(self, velocities=None) -> None:
        """Forget the predicted velocities (or set them, (N, 2) m/s)."""
        self._v = None if velocities is None else np.array(velocities, dtype=float)

    def pair_bounds(self, positions: np.ndarray, velocities: np.ndarray, active=None):
        """Pairs (i, j) within R, their unit normals n_ij (P, 2) and lower bounds L_ij on n.(u_i - u_j)."""
        i, j, x = neighbour_pairs(positions, self.R, active)
        if len(i) == 0:
            return i, j, np.zeros((0, 2)), np.zeros(0)
        dp = positions[i] - positions[j]
        xs = np.maximum(x, 1e-12)
        n = dp / xs[:, None]
        w = np.einsum("ij,ij->i", n, velocities[i] - velocities[j])
        D, T, b, tau = self.D, self.T, self.b, self.tau
        cA = D - x - b * np.minimum(0.0, w)  # (A)
        LA = np.where(cA <= 0, cA / (T - b), np.inf)
        LB = self.gamma * (D - x - tau * w) / T  # (B)
        L = np.minimum(np.maximum(LA, LB), 2.0 * self.vmax)
        return i, j, n, L

    def obstacle_bounds(self, positions: np.ndarray, velocities: np.ndarray, active):
        """Sensed (robot, obstacle) pairs: robot rows, outward normals (P, 2) and lower bounds L_io on n.u_i
        (the robot's whole constraint: the obstacle does not move)."""
        if self.obstacles is None:
            return np.zeros(0, np.int64), np.zeros((0, 2)), np.zeros(0)
        from ..core.obstacles import sensed

        P = self.obstacles
        act = np.ones(len(positions), bool) if active is None else np.asarray(active, bool)
        rob, obs, x, n = sensed(
            positions, act, self.R, P.kind, P.geo, P.safe, P.origin, P.h, P.gx, P.gy, P.start, P.items
        )
        w = np.einsum("ij,ij->i", n, velocities[rob])
        D, T, b, tau = P.safe[obs] + self.margin, self.T, self.b, self.tau
        cA = D - x - b * np.minimum(0.0, w)  # (A)
        LA = np.where(cA <= 0, cA / (T - b), np.inf)
        LB = self.gamma * (D - x - tau * w) / T  # (B)
        return rob, n, np.minimum(np.maximum(LA, LB), self.vmax)

    def filter(self, positions, u_nominal, active=None, velocities=None, headings=None):
        """Safe controls and a report.

        positions: (N, 2) m; u_nominal: (N, 2) (integrator: planar velocity; unicycle: [forward, turn]);
        active: (N,) bool (inactive rows pass through); velocities: (N, 2) m/s measured planar
        velocities (else predicted); headings: (N,) rad, required for the unicycle.
        Returns ``(u_safe (N, 2), info)``; info: modified (robots changed), constrained (changed by a
        pair constraint), clipped (changed only by the speed/turn bound), infeasible, pairs (within R),
        max_change (max ||u_safe - u_nom||).
        """
        p = np.asarray(positions, dtype=float)
        u0 = np.asarray(u_nominal, dtype=float)
        N = len(p)
        if p.shape != (N, 2) or u0.shape != (N, 2):
            raise ValueError(f"positions, u_nominal: got {p.shape}, {u0.shape}, expected ({N}, 2) each")
        act = np.ones(N, dtype=bool) if active is None else np.asarray(active, dtype=bool)
        uni = self.dynamics == "unicycle"
        if uni:
            if headings is None:
                raise ValueError("headings: required (N,) radians for the unicycle guard")
            th = np.asarray(headings, dtype=float)
            h = np.column_stack([np.cos(th), np.sin(th)])
        if velocities is not None:
            v = np.asarray(velocities, dtype=float)
            if v.shape != (N, 2):
                raise ValueError(f"velocities: got shape {v.shape}, expected ({N}, 2)")
        else:
            if self._v is None or self._v.shape != (N, 2):
                self._v = np.zeros((N, 2))
            v = self._v
        i, j, n, L = self.pair_bounds(p, v, act)

        u = u0.copy()
        vm = self.vmax
        # bounds first: speed (and turn rate), the nominal's projection on the disc
        if uni:
            u[:, 0] = np.clip(u[:, 0], -vm, vm)
            if self.turn_rate_max is not None:
                u[:, 1] = np.clip(u[:, 1], -self.turn_rate_max, self.turn_rate_max)
            planar = u[:, :1] * h
        else:
            sp = np.hypot(u[:, 0], u[:, 1])
            over = sp > vm
            u[over] *= (vm / sp[over])[:, None]
            planar = u
        u[~act] = u0[~act]
        # half of every pair constraint: robot i: n.u_i >= L/2, robot j: (-n).u_j >= L/2; obstacles whole
        orows, onormals, oL = self.obstacle_bounds(p, v, act)
        rows = np.concatenate([i, j, orows])
        normals = np.concatenate([n, -n, onormals])
        need = np.concatenate([0.5 * L, 0.5 * L, oL])
        slack = np.einsum("ij,ij->i", normals, planar[rows]) - need
        tol = 1e-12 * max(1.0, vm)
        violated = np.unique(rows[slack < -tol])
        infeasible = 0
        if len(violated):
            order = np.argsort(rows, kind="stable")
            rows_s, normals_s, need_s = rows[order], normals[order], need[order]
            starts = np.searchsorted(rows_s, violated, side="left")
            ends = np.searchsorted(rows_s, violated, side="right")
            for k, s0, s1 in zip(violated, starts, ends):
                A, c = normals_s[s0:s1], need_s[s0:s1]
                if uni:
                    vf, ok = solve_speed_interval(float(u[k, 0]), A @ h[k], c, vm)
                    u[k, 0] = vf
                else:
                    u[k], ok = solve_disc_qp(u0[k], A, c, vm)
                infeasible += not ok
        change = np.hypot(*(u - u0).T)
        changed = change > 0
        constrained = np.zeros(N, dtype=bool)
        constrained[violated] = True
        info = {
            "modified": int(np.count_nonzero(changed)),
            "constrained": int(np.count_nonzero(constrained & changed)),
            "clipped": int(np.count_nonzero(changed & ~constrained)),
            "infeasible": int(infeasible),
            "pairs": int(len(i)),
            "obstacles": int(len(orows)),
            "max_change": float(np.max(change)) if N else 0.0,
        }
        # predicted velocities for the next call (exact servo model, heading frozen over the period)
        pl = u[:, :1] * h if uni else u
        self._v = self.a * v + (1.0 - self.a) * np.where(act[:, None], pl, 0.0)
        st = self.stats
        st["calls"] += 1
        st["modified_steps"] += info["modified"] > 0
        st["modified"] += info["modified"]
        st["constrained"] += info["constrained"]  # changed by a pair constraint (not only the speed bound)
        st["infeasible"] += infeasible
        st["max_change"] = max(st["max_change"], info["max_change"])
        return u, info

    def summary(self) -> dict:
        """Totals over the calls so far: calls, modified_steps, modified (robot-steps), constrained (robot-steps
        a pair constraint changed), infeasible, max_change."""
        return dict(self.stats, margin=self.margin)
