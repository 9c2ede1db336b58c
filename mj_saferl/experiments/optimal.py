"""Numerical optimal costs of one robot's unconstrained goal-reaching problem (the reference of J / J_opt).

The unicycle (Section IV-B) has no closed-form optimal value: ``unicycle_optimal_cost`` solves
min_u int_0^T_a (||z~||^2 + ||u||^2) dt by direct single shooting (controls piecewise constant on a grid,
explicit Euler on a finer one, scipy L-BFGS-B with a finite-difference gradient of the compiled cost),
for z~ = (p - p^d, cos th - cd, sin th - sd) with the bearing heading (cd, sd) = (p^d - p) / ||p^d - p||,
the critic's own error of heading_mode "bearing". T_a is the time the robot enters its goal region
(||p - p^d|| <= goal_radius, where the episode removes it, Section IV-B) or the horizon, whichever comes
first; the crossing step counts in proportion (linear interpolation of the distance). No speed limit, no
neighbours. The integrator's optimum is closed-form: V*(z~) = ||z~||^2 (``integrator_optimal_cost``).
"""

from __future__ import annotations

import numpy as np

from ..core.jit import njit


def integrator_optimal_cost(start, goal) -> float:
    """V*(z~(0)) = ||p(0) - p^d||^2 (m^2): the optimum of int ||z~||^2 + ||u||^2 for z~' = u (u* = -z~)."""
    d = np.asarray(start, float) - np.asarray(goal, float)
    return float(d @ d)


@njit(error_model="python", inline="always")
def _running(x, y, th, d):
    """||z~||^2 at (x, y, th) relative to the goal, d = ||(x, y)||, with the bearing heading."""
    cd, sd = -x / d, -y / d
    c, s = np.cos(th) - cd, np.sin(th) - sd
    return x * x + y * y + c * c + s * s


@njit(error_model="python")
def _rollout(u, k0, x, y, th, goal_radius, hold, dt, X):
    """Cost from piece k0 on (state (x, y, th) at its start) of the controls u (2 K,) = (v_0, w_0, v_1, ...), each
    held for ``hold`` Euler steps of dt; integration stops inside goal_radius (the step that enters counts in
    proportion lam, the distance interpolated linearly). X (K + 1, 4) or (0, 4): if it has rows, the state
    and the cost so far at the start of every piece are stored (x, y, th, J) and X[K, 3] = -1 - (the piece
    of arrival), or K if none. Returns the cost."""
    K = len(u) // 2
    d = np.sqrt(x * x + y * y)
    J = 0.0
    store = X.shape[0] > 0
    if d <= goal_radius:
        if store:
            X[K, 3] = k0
        return 0.0
    l0 = _running(x, y, th, d)
    for k in range(k0, K):
        if store:
            X[k, 0], X[k, 1], X[k, 2], X[k, 3] = x, y, th, J
        v, w = u[2 * k], u[2 * k + 1]
        uu = v * v + w * w
        for _ in range(hold):
            xn, yn, thn = x + dt * v * np.cos(th), y + dt * v * np.sin(th), th + dt * w
            dn = np.sqrt(xn * xn + yn * yn)
            if dn <= goal_radius:  # the step enters the goal region at fraction lam
                lam = (d - goal_radius) / (d - dn) if d > dn else 1.0
                if store:
                    X[K, 3] = k
                return J + lam * dt * (uu + l0)  # l0: the state cost at the step's start (the rest is ~lam^2)
            l1 = _running(xn, yn, thn, dn)
            J += dt * (uu + 0.5 * (l0 + l1))
            x, y, th, d, l0 = xn, yn, thn, dn, l1
    if store:
        X[K, 3] = K
    return J


@njit(error_model="python")
def _unicycle_cost(u, x0, y0, th0, goal_radius, hold, dt):
    """Cost of the control sequence u from (x0, y0, th0) relative to the goal (see _rollout)."""
    return _rollout(u, 0, x0, y0, th0, goal_radius, hold, dt, np.zeros((0, 4)))


@njit(error_model="python")
def _unicycle_grad(u, x0, y0, th0, goal_radius, hold, dt, h):
    """(cost, central-difference gradient) of _unicycle_cost. A perturbation of piece k changes nothing before
    it, so each difference re-simulates from the stored state at piece k only; pieces after the arrival have
    gradient 0 (a perturbation of +-h there cannot move the arrival earlier)."""
    K = len(u) // 2
    X = np.empty((K + 1, 4))
    J = _rollout(u, 0, x0, y0, th0, goal_radius, hold, dt, X)
    ka = int(X[K, 3])
    g = np.zeros(len(u))
    up = u.copy()
    none = np.zeros((0, 4))
    for k in range(min(ka + 1, K)):
        x, y, th = X[k, 0], X[k, 1], X[k, 2]
        for c in range(2):
            j = 2 * k + c
            up[j] = u[j] + h
            a = _rollout(up, k, x, y, th, goal_radius, hold, dt, none)
            up[j] = u[j] - h
            b = _rollout(up, k, x, y, th, goal_radius, hold, dt, none)
            up[j] = u[j]
            g[j] = (a - b) / (2 * h)
    return J, g


def _turn_then_go(x0, y0, th0, K, hold, dt, goal_radius, speed=1.0):
    """An initial guess: turn to the goal at 1 rad/s, then drive at ``speed`` until inside the region."""
    u = np.zeros(2 * K)
    err = np.angle(np.exp(1j * (np.arctan2(-y0, -x0) - th0)))
    t_turn = abs(err)
    d = np.hypot(x0, y0) - goal_radius
    for k in range(K):
        t = k * hold * dt
        if t < t_turn:
            u[2 * k + 1] = np.sign(err)
        elif t < t_turn + d / speed:
            u[2 * k] = speed
    return u


def unicycle_optimal_cost(
    start,
    heading,
    goal,
    goal_radius: float = 1.0,
    horizon: float = 30.0,
    hold: float = 0.1,
    dt: float = 0.01,
    guesses=(),
    maxiter: int = 500,
) -> dict:
    """The numerical optimum of one unicycle's problem (see the module docstring).

    start, goal: (2,) m; heading: rad; hold: s per control piece; dt: s Euler step; guesses: extra initial
    control sequences as (T, 2) arrays sampled every ``hold`` seconds (e.g. a logged closed loop), padded
    with zeros or cut to the horizon. Returns {"J": the best cost, "u": (K, 2) its controls, "reached": whether
    the region was entered within the horizon, "starts": how many initial guesses were solved}.
    """
    from scipy.optimize import minimize

    x0, y0 = float(start[0] - goal[0]), float(start[1] - goal[1])
    steps = max(1, round(hold / dt))
    K = int(np.ceil(horizon / (steps * dt)))
    inits = [
        _turn_then_go(x0, y0, float(heading), K, steps, dt, goal_radius),
        _turn_then_go(x0, y0, float(heading), K, steps, dt, goal_radius, speed=2.0),
    ]
    for g in guesses:
        g = np.asarray(g, float)[:K]
        u = np.zeros((K, 2))
        u[: len(g)] = g
        inits.append(u.ravel())
    best = None
    args = (x0, y0, float(heading), float(goal_radius), steps, float(dt), 1e-6)
    for u0 in inits:
        res = minimize(
            _unicycle_grad,
            u0,
            args=args,
            jac=True,
            method="L-BFGS-B",
            options={"maxiter": maxiter, "maxcor": 30, "ftol": 1e-10, "gtol": 1e-6},
        )
        if best is None or res.fun < best.fun:
            best = res
    assert best is not None  # inits holds at least the two turn-then-go guesses
    u = best.x.reshape(K, 2)
    return {
        "J": float(best.fun),
        "u": u,
        "reached": _reached(best.x, x0, y0, float(heading), goal_radius, steps, dt),
        "starts": len(inits),
    }


def _reached(u, x0, y0, th0, goal_radius, hold, dt) -> bool:
    x, y, th = x0, y0, th0
    for k in range(len(u) // 2):
        for _ in range(hold):
            x, y, th = x + dt * u[2 * k] * np.cos(th), y + dt * u[2 * k] * np.sin(th), th + dt * u[2 * k + 1]
            if np.hypot(x, y) <= goal_radius:
                return True
    return False
