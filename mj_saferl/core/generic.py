"""Algorithm 1 for any registered control-affine model z' = f(z) + g(z) u (1): the generic path.

The kernel's written-out fast paths cover the paper's two models (f = 0); a robot type with kernel_model
"generic" runs this NumPy form of the same equations on its own f and g, once per control period, while
physics, audit and logging stay in the compiled loop. Arrays: one row per robot; z, zt (N, n), W (N, eta),
gV (N, 2) = dV_ii/dp_i of the repulsive potential (10) (position part of z).
"""

from __future__ import annotations

import numpy as np

from .basis import QuadraticBasis
from .dynamics import Dynamics


def errors(dyn: Dynamics, p, th, goals, goal_th=None, heading_fixed: bool = False):
    """(z, z~ = z - z^d): z^d = the goal position and, with a heading, the bearing to the goal (or the fixed
    goal heading) as (cos, sin) — the kernel's convention."""
    z = dyn.state(p, th)
    if dyn.n == 2:
        return z, z - goals
    if heading_fixed:
        cd, sd = np.cos(goal_th), np.sin(goal_th)
    else:
        d = goals - p
        nrm = np.linalg.norm(d, axis=1)
        safe = np.where(nrm > 0, nrm, 1.0)
        cd, sd = np.where(nrm > 0, d[:, 0] / safe, 1.0), np.where(nrm > 0, d[:, 1] / safe, 0.0)
    return z, z - np.column_stack([goals, cd, sd])


def terms(basis: QuadraticBasis, dyn: Dynamics, z, zt, W, u_hat, alpha, F, stabiliser, margin):
    """(e, sigma, m, Upsilon, W_dot) of (22), (23) and the Section IV stabiliser, with f:

    e = z~^T z~ + dV^T f - 1/4 dV^T g g^T dV            (22) at the critic's own control -1/2 g^T dV
    sigma = dphi (f - 1/2 g g^T dV),  m = ||sigma||^2 + 1,  dV = dphi^T W
    W_dot = -alpha sigma e / m^2 - alpha F W              (23)
          + alpha/2 Upsilon dphi g g^T dK,  dK = 2 z~, Upsilon = 1 iff dK^T (f + g u^) >= -c ||dK||^2."""
    J = basis.dphi(zt)  # (N, eta, n)
    f, g = dyn.f(z), dyn.g(z)  # (N, n), (N, n, m)
    dV = np.einsum("nki,nk->ni", J, W)  # dphi^T W (N, n)
    gTdV = np.einsum("nim,ni->nm", g, dV)
    e = np.einsum("ni,ni->n", zt, zt) + np.einsum("ni,ni->n", dV, f) - 0.25 * np.einsum("nm,nm->n", gTdV, gTdV)
    drift = f - 0.5 * np.einsum("nim,nm->ni", g, gTdV)
    sigma = np.einsum("nki,ni->nk", J, drift)
    m = 1.0 + np.einsum("nk,nk->n", sigma, sigma)
    W_dot = -alpha * sigma * (e / m**2)[:, None] - alpha * F * W
    ups = np.zeros(len(z))
    if stabiliser:
        dK = 2.0 * zt
        decay = np.einsum("ni,ni->n", dK, f + np.einsum("nim,nm->ni", g, u_hat))
        ups = (decay + margin * np.einsum("ni,ni->n", dK, dK) >= 0.0).astype(float)
        gTdK = np.einsum("nim,ni->nm", g, dK)
        W_dot = W_dot + 0.5 * alpha * ups[:, None] * np.einsum("nki,nim,nm->nk", J, g, gTdK)
    return e, sigma, m, ups, W_dot


def control(basis: QuadraticBasis, dyn: Dynamics, z, zt, W, gV):
    """(21): u = -1/2 g^T (dphi^T W + dV_ii/dz~), dV_ii on the position part (N, m)."""
    dV = np.einsum("nki,nk->ni", basis.dphi(zt), W)
    dV[:, :2] += gV
    return -0.5 * np.einsum("nim,ni->nm", dyn.g(z), dV)


def critic_step(
    basis: QuadraticBasis,
    dyn: Dynamics,
    z,
    zt,
    W,
    gV,
    active,
    *,
    alpha,
    F,
    stabiliser,
    margin,
    switch_applied: bool,
    learn: bool,
    dt: float,
):
    """Lines 3-4 of Algorithm 1 for every active robot: W^_i by an Euler step of (23) (in place), then (21)
    with the new W^. Inactive rows: u = 0, W kept. Returns u (N, m)."""
    a = np.asarray(active, dtype=bool)
    za, zta, Wa, gVa = z[a], zt[a], W[a], gV[a]
    u_hat = control(basis, dyn, za, zta, Wa, gVa if switch_applied else np.zeros_like(gVa))  # (21) or (20)
    *_, W_dot = terms(basis, dyn, za, zta, Wa, u_hat, alpha, F, stabiliser, margin)
    if learn:
        W[a] = Wa + dt * W_dot
    u = np.zeros((len(z), dyn.m))
    u[a] = control(basis, dyn, za, zta, W[a], gVa)
    return u


def servo_targets(dyn: Dynamics, z, u, drive: str):
    """What the actuators take: "direct" the world velocity (f + g u) of the x, y joints; "unicycle" u."""
    if drive == "unicycle":
        return u
    return (dyn.f(z) + np.einsum("nim,nm->ni", dyn.g(z), u))[:, :2]
