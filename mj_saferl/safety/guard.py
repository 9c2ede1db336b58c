"""A distributed sampled-data safety layer (a discrete-time barrier filter); its step is compiled (core.guard_step).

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

from ..core import guard_step as _gs
from ..core import obstacles as _ob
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


# -- per-robot solvers (compiled: mj_saferl.core.guard_step) ------------------------------------------


def solve_disc_qp(u0: np.ndarray, A: np.ndarray, c: np.ndarray, vmax: float):
    """min ||u - u0||^2 s.t. A u >= c (rows unit normals), ||u|| <= vmax; exact for 2-D.

    KKT candidates of a strictly convex 2-D QP: u0, its radial projection on the circle, its foot on
    each line, every line-line and line-circle intersection; the nearest feasible one is the optimum.
    Returns (u, feasible). Infeasible: the disc point maximising the smallest slack.
    """
    A = np.ascontiguousarray(A, dtype=float).reshape(-1, 2)
    x, y, ok = _gs.solve_disc(float(u0[0]), float(u0[1]), A, np.ascontiguousarray(c, dtype=float), float(vmax))
    return np.array([x, y]), bool(ok)


def solve_speed_interval(v0: float, alpha: np.ndarray, c: np.ndarray, vmax: float):
    """min (v - v0)^2 s.t. alpha_k v >= c_k, |v| <= vmax (the unicycle's forward speed). Returns (v, feasible)."""
    v, ok = _gs.solve_interval(
        float(v0), np.ascontiguousarray(alpha, dtype=float), np.ascontiguousarray(c, dtype=float), float(vmax)
    )
    return float(v), bool(ok)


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
        self.obstacles = obstacles if obstacles is not None else _ob.pack((), r, R)  # obstacles.Packed
        # the compiled step's constants and running totals (kernel.run updates the same arrays in the loop)
        self.params = _gs.GuardParams(
            on=True,
            unicycle=dynamics == "unicycle",
            R=self.R,
            D=self.D,
            margin=self.margin,
            T=self.T,
            tau=self.tau,
            b=self.b,
            gamma=self.gamma,
            vmax=self.vmax,
            wmax=np.inf if self.turn_rate_max is None else self.turn_rate_max,
            stats=np.zeros(5, np.int64),
            max_change=np.zeros(1),
        )

    def reset(self, velocities=None) -> None:
        """Forget the predicted velocities (or set them, (N, 2) m/s)."""
        self._v = None if velocities is None else np.array(velocities, dtype=float)

    def filter(self, positions, u_nominal, active=None, velocities=None, headings=None):
        """Safe controls and a report.

        positions: (N, 2) m; u_nominal: (N, 2) (integrator: planar velocity; unicycle: [forward, turn]);
        active: (N,) bool (inactive rows pass through); velocities: (N, 2) m/s measured planar
        velocities (else predicted); headings: (N,) rad, required for the unicycle.
        Returns ``(u_safe (N, 2), info)``; info: modified (robots changed), constrained (changed by a
        pair constraint), clipped (changed only by the speed/turn bound), infeasible, pairs (within R),
        obstacles (sensed robot-obstacle pairs), max_change (max ||u_safe - u_nom||).
        """
        p = np.ascontiguousarray(positions, dtype=float)
        u = np.array(u_nominal, dtype=float)
        N = len(p)
        if p.shape != (N, 2) or u.shape != (N, 2):
            raise ValueError(f"positions, u_nominal: got {p.shape}, {u.shape}, expected ({N}, 2) each")
        act = np.ones(N, dtype=bool) if active is None else np.ascontiguousarray(active, dtype=bool)
        uni = self.dynamics == "unicycle"
        cs = np.zeros((N, 2))
        if uni:
            if headings is None:
                raise ValueError("headings: required (N,) radians for the unicycle guard")
            th = np.asarray(headings, dtype=float)
            cs[:, 0], cs[:, 1] = np.cos(th), np.sin(th)
        if velocities is not None:
            v = np.ascontiguousarray(velocities, dtype=float)
            if v.shape != (N, 2):
                raise ValueError(f"velocities: got shape {v.shape}, expected ({N}, 2)")
        else:
            if self._v is None or self._v.shape != (N, 2):
                self._v = np.zeros((N, 2))
            v = self._v
        i, j, d = neighbour_pairs(p, self.R, act)
        modified, constrained, clipped, infeasible, pairs, obstacles, max_change = _gs.filter_step(
            self.params, p, v, cs, act, u, i, j, d, len(i), self.obstacles
        )
        info = {
            "modified": int(modified),
            "constrained": int(constrained),
            "clipped": int(clipped),
            "infeasible": int(infeasible),
            "pairs": int(pairs),
            "obstacles": int(obstacles),
            "max_change": float(max_change),
        }
        # predicted velocities for the next call (exact servo model, heading frozen over the period)
        pl = u[:, :1] * cs if uni else u
        self._v = self.a * v + (1.0 - self.a) * np.where(act[:, None], pl, 0.0)
        return u, info

    def summary(self) -> dict:
        """Totals over the calls so far (here and in kernel.run): calls, modified_steps, modified (robot-steps),
        constrained (robot-steps a pair constraint changed), infeasible, max_change."""
        st = self.params.stats
        return {
            "calls": int(st[_gs.CALLS]),
            "modified_steps": int(st[_gs.MODIFIED_STEPS]),
            "modified": int(st[_gs.MODIFIED]),
            "constrained": int(st[_gs.CONSTRAINED]),
            "infeasible": int(st[_gs.INFEASIBLE]),
            "max_change": float(self.params.max_change[0]),
            "margin": self.margin,
        }
