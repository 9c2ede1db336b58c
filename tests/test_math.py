"""Basis, potential and critic against closed forms and finite differences (no MuJoCo)."""

import sys

import numpy as np
import pytest

from mj_saferl.core.basis import QuadraticBasis
from mj_saferl.core.critic import CriticParams, bellman_residual, critic_terms
from mj_saferl.core.dynamics import INTEGRATOR, UNICYCLE
from mj_saferl.core.potential import PotentialUndefined, neighbour_pairs, pair_potential, potential_and_gradient


def test_math_modules_do_not_import_mujoco():
    import subprocess

    code = (
        "import sys; import mj_saferl.core.dynamics, mj_saferl.core.basis, mj_saferl.core.potential, mj_saferl.core.critic, "
        "mj_saferl.core.controller, mj_saferl.config, mj_saferl.scenarios, mj_saferl.experiments.metrics; print('mujoco' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"


@pytest.mark.parametrize("n,eta", [(2, 3), (4, 10)])
def test_basis_size_and_jacobian(n, eta, rng):
    b = QuadraticBasis(n)
    assert b.eta == eta
    z = rng.normal(size=(5, n))
    J = b.dphi(z)
    h = 1e-6
    for l in range(n):
        dz = np.zeros(n)
        dz[l] = h
        fd = (b.phi(z + dz) - b.phi(z - dz)) / (2 * h)
        np.testing.assert_allclose(J[:, :, l], fd, atol=1e-8)
    W = rng.normal(size=(5, eta))
    np.testing.assert_allclose(b.grad_value(z, W), np.einsum("nkj,nk->nj", J, W), atol=1e-12)


def test_integrator_basis_order():
    b = QuadraticBasis(2)
    np.testing.assert_allclose(b.phi(np.array([[2.0, 3.0]])), [[4.0, 6.0, 9.0]])  # [x^2, xy, y^2]


def test_potential_values_and_gradient(rng):
    R, r = 1.0, 0.1
    # (10) by hand at d = 0.5: ((0.25 - 1) / (0.25 - 0.01))^2
    assert pair_potential(np.array([0.5]), R, r)[0] == pytest.approx(((0.25 - 1) / (0.24)) ** 2)
    assert pair_potential(np.array([1.2]), R, r)[0] == 0.0
    p = np.array([[0.0, 0.0], [0.4, 0.3], [0.9, -0.2], [5.0, 5.0]])
    V, G = potential_and_gradient(p, R, r)
    h = 1e-7
    for i in range(len(p)):
        for k in range(2):
            dp = np.zeros_like(p)
            dp[i, k] = h
            # dV_ii/dp_i: only V_ii's own terms, i.e. sum_j V_ij with j != i
            Vp, _ = potential_and_gradient(p + dp, R, r)
            Vm, _ = potential_and_gradient(p - dp, R, r)
            assert G[i, k] == pytest.approx((Vp[i] - Vm[i]) / (2 * h), rel=1e-5, abs=1e-6)
    assert V[3] == 0.0 and np.all(G[3] == 0.0)


def test_potential_undefined_inside_r():
    p = np.array([[0.0, 0.0], [0.05, 0.0], [3.0, 0.0]])
    with pytest.raises(PotentialUndefined, match="robots 0 and 1 at centre distance 0.05"):
        potential_and_gradient(p, 1.0, 0.1)
    with pytest.raises(PotentialUndefined):
        pair_potential(np.array([0.1]), 1.0, 0.1)


def test_neighbour_pairs_dense_and_tree_agree(rng):
    import mj_saferl.core.potential as pot

    p = rng.uniform(-10, 10, size=(400, 2))
    i1, j1, d1 = neighbour_pairs(p, 1.0)
    old = pot.DENSE_LIMIT
    try:
        pot.DENSE_LIMIT = 1000
        i2, j2, d2 = neighbour_pairs(p, 1.0)
    finally:
        pot.DENSE_LIMIT = old
    assert sorted(zip(i1.tolist(), j1.tolist())) == sorted(zip(i2.tolist(), j2.tolist()))
    active = np.ones(400, dtype=bool)
    active[::2] = False
    i3, j3, _ = neighbour_pairs(p, 1.0, active)
    assert active[i3].all() and active[j3].all()


def test_optimal_integrator_weights_zero_residual(rng):
    # V* = ||z~||^2, W* = [1, 0, 1], u* = -z~  =>  e = 0 everywhere (22)
    b = QuadraticBasis(2)
    z = rng.normal(size=(20, 2)) * 3
    W = np.tile([1.0, 0.0, 1.0], (20, 1))
    e = bellman_residual(b, INTEGRATOR, z, z, W)
    np.testing.assert_allclose(e, 0.0, atol=1e-12)
    u = -0.5 * np.einsum("nim,ni->nm", INTEGRATOR.g(z), b.grad_value(z, W))  # (20)
    np.testing.assert_allclose(u, -z)


@pytest.mark.parametrize("dyn", [INTEGRATOR, UNICYCLE])
def test_learning_law_is_normalised_gradient_of_squared_residual(dyn, rng):
    b = QuadraticBasis(dyn.n)
    z = rng.normal(size=(6, dyn.n))
    W = rng.normal(size=(6, b.eta))
    p = CriticParams(alpha=0.3, F=0.2, stabiliser=False, learning="paper")
    t = critic_terms(b, p, dyn, z, z, W)
    # sigma = de/dW, checked by finite differences of (22)
    h = 1e-6
    for k in range(b.eta):
        dW = np.zeros_like(W)
        dW[:, k] = h
        fd = (bellman_residual(b, dyn, z, z, W + dW) - bellman_residual(b, dyn, z, z, W - dW)) / (2 * h)
        np.testing.assert_allclose(t.sigma[:, k], fd, rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(t.m, np.sum(t.sigma**2, axis=1) + 1)
    # (23): -alpha sigma/m^2 e - alpha F W
    expect = -p.alpha * t.sigma * (t.e / t.m**2)[:, None] - p.alpha * p.F * W
    np.testing.assert_allclose(t.W_dot, expect)


def test_stabiliser_term_and_switch(rng):
    b = QuadraticBasis(2)
    z = rng.normal(size=(4, 2))
    W = np.zeros((4, 3))
    p = CriticParams(alpha=0.5, F=0.0, stabiliser=True, stabiliser_margin=0.0, learning="paper")
    t = critic_terms(b, p, INTEGRATOR, z, z, W)
    # W = 0: u^ = 0, dK^T(f + g u^) = 0 -> Upsilon = 1; term = alpha/2 dphi g g^T 2 z~ = 2 alpha phi
    assert np.all(t.upsilon == 1)
    np.testing.assert_allclose(t.W_dot, 2 * p.alpha * b.phi(z))
    # W* decreases K at rate 2||z~||^2 = ||dK||^2 / 2: off for c < 1/2, on for c > 1/2
    Ws = np.tile([1.0, 0.0, 1.0], (4, 1))
    assert np.all(critic_terms(b, CriticParams(stabiliser_margin=0.25), INTEGRATOR, z, z, Ws).upsilon == 0)
    assert np.all(critic_terms(b, CriticParams(stabiliser_margin=0.75), INTEGRATOR, z, z, Ws).upsilon == 1)
    # W* is an equilibrium of the extrapolated law too: e = 0 at every state, and (20) = -z~ decays K fast enough
    ext = critic_terms(b, CriticParams(stabiliser_margin=0.25, learning="extrapolated"), INTEGRATOR, z, z, Ws)
    np.testing.assert_allclose(ext.W_dot, 0.0, atol=1e-12)
    # a control that pushes away from the goal switches it on
    away = critic_terms(b, CriticParams(), INTEGRATOR, z, z, Ws, u_switch=z.copy())
    assert np.all(away.upsilon == 1)


@pytest.mark.parametrize("dyn", [INTEGRATOR, UNICYCLE])
def test_kernel_terms_match_the_matrix_forms(dyn, rng):
    # the kernel writes the basis out per model; check it against dphi (N, eta, n) and g (N, n, m) as matrices
    b = QuadraticBasis(dyn.n)
    th = rng.uniform(-3, 3, 6)
    z = dyn.state(rng.normal(size=(6, 2)), th if dyn.n == 4 else None)
    zt = z - dyn.state(rng.normal(size=(6, 2)), rng.uniform(-3, 3, 6) if dyn.n == 4 else None)
    W = rng.normal(size=(6, b.eta))
    J, g = b.dphi(zt), dyn.g(z)
    gTgrad = np.einsum("nim,nki,nk->nm", g, J, W)  # g^T dphi^T W
    e = np.einsum("ni,ni->n", zt, zt) - 0.25 * np.einsum("nm,nm->n", gTgrad, gTgrad)  # (22), f = 0
    sigma = np.einsum("nki,nim,nm->nk", J, g, -0.5 * gTgrad)  # dphi (-1/2 g g^T dphi^T W)
    t = critic_terms(b, CriticParams(alpha=1.0, stabiliser=False, learning="paper"), dyn, z, zt, W)
    np.testing.assert_allclose(t.e, e, atol=1e-12)
    np.testing.assert_allclose(t.sigma, sigma, atol=1e-12)
    m = 1 + np.einsum("nk,nk->n", sigma, sigma)
    np.testing.assert_allclose(t.W_dot, -sigma * (e / m**2)[:, None], atol=1e-12)  # (23), F = 0


def test_unicycle_g_matches_heading_kinematics():
    th = np.array([0.3, -2.0])
    z = np.column_stack([[1.0, 2.0], [0.0, -1.0], np.cos(th), np.sin(th)])
    g = UNICYCLE.g(z)
    u = np.array([[2.0, 0.5], [1.0, -1.0]])
    zd = np.einsum("nim,nm->ni", g, u)
    np.testing.assert_allclose(zd[:, 0], u[:, 0] * np.cos(th))
    np.testing.assert_allclose(zd[:, 1], u[:, 0] * np.sin(th))
    np.testing.assert_allclose(zd[:, 2], -np.sin(th) * u[:, 1])  # d/dt cos = -sin * omega
    np.testing.assert_allclose(zd[:, 3], np.cos(th) * u[:, 1])


def _reference_terms(dyn, b, z, zt, W, alpha, F, stabiliser, margin, u_hat):
    """(22), (23) and the Section IV stabiliser from the matrix forms dphi (N, eta, n), g (N, n, m): e, sigma, W_dot."""
    J, g = b.dphi(zt), dyn.g(z)
    gTgrad = np.einsum("nim,nki,nk->nm", g, J, W)  # g^T dphi^T W
    e = np.einsum("ni,ni->n", zt, zt) - 0.25 * np.einsum("nm,nm->n", gTgrad, gTgrad)  # (22), f = 0
    sigma = np.einsum("nki,nim,nm->nk", J, g, -0.5 * gTgrad)  # dphi (-1/2 g g^T dphi^T W)
    m = 1 + np.einsum("nk,nk->n", sigma, sigma)
    W_dot = -alpha * sigma * (e / m**2)[:, None] - alpha * F * W  # (23)
    if stabiliser:
        dK = 2 * zt  # K = z~^T z~
        decay = np.einsum("ni,nim,nm->n", dK, g, u_hat)  # dK^T (f + g u^), f = 0
        ups = decay + margin * np.einsum("ni,ni->n", dK, dK) >= 0
        st = np.einsum("nki,nim,njm,nj->nk", J, g, g, dK)  # dphi g g^T dK
        W_dot = W_dot + 0.5 * alpha * ups[:, None] * st
    return e, sigma, W_dot


@pytest.mark.parametrize("dyn,heading_fixed", [(INTEGRATOR, False), (UNICYCLE, False), (UNICYCLE, True)])
def test_kernel_extrapolated_terms_match_the_matrix_forms(dyn, heading_fixed, rng):
    # the law "extrapolated": the paper's terms on the trajectory plus, with rate alpha * gain, the average over the
    # extrapolation states z_k (around the robot's own goal) of (22)/(23) and the stabiliser judged on (20) at z_k
    from mj_saferl.core import kernel

    b = QuadraticBasis(dyn.n)
    N = 5
    th = rng.uniform(-3, 3, N)
    goals = rng.normal(size=(N, 2))
    gh = rng.uniform(-3, 3, N)
    z = dyn.state(goals + rng.normal(size=(N, 2)) * 2, th if dyn.n == 4 else None)
    if dyn.n == 4:
        bearing = goals - z[:, :2]
        bearing /= np.linalg.norm(bearing, axis=1)[:, None]
        zd_head = np.column_stack([np.cos(gh), np.sin(gh)]) if heading_fixed else bearing
        zt = z - np.column_stack([goals, zd_head])
    else:
        zt = z - goals
    W = rng.normal(size=(N, b.eta)) + b.identity_weights()
    prm = CriticParams(
        alpha=0.7,
        F=0.1,
        stabiliser_margin=0.1,
        learning="extrapolated",
        extrapolation_points=7,
        extrapolation_radius=1.3,
        extrapolation_gain=3.0,
    )
    u_hat = -0.5 * np.einsum("nim,nki,nk->nm", dyn.g(z), b.dphi(zt), W)  # (20) judged on the trajectory
    t = critic_terms(b, prm, dyn, z, zt, W, goal_headings=gh if heading_fixed else None)
    e, sigma, W_dot = _reference_terms(dyn, b, z, zt, W, 0.7, 0.1, True, 0.1, u_hat)
    ext = kernel.extrapolation_set(dyn.n, 7, 1.3)
    for k in range(7):  # z_k = p^d + (x_k, y_k), heading th_k
        zk = dyn.state(goals + ext[k, :2], np.full(N, np.arctan2(ext[k, 3], ext[k, 2])) if dyn.n == 4 else None)
        if dyn.n == 4:
            head = np.column_stack([np.cos(gh), np.sin(gh)]) if heading_fixed else np.tile(-ext[k, :2] / 1.3, (N, 1))
            ztk = zk - np.column_stack([goals, head])
        else:
            ztk = zk - goals
        uk = -0.5 * np.einsum("nim,nki,nk->nm", dyn.g(zk), b.dphi(ztk), W)  # (20) at z_k
        _, _, Wk = _reference_terms(dyn, b, zk, ztk, W, 0.7 * 3.0, 0.0, True, 0.1, uk)
        W_dot = W_dot + Wk / 7
    np.testing.assert_allclose(t.e, e, atol=1e-12)
    np.testing.assert_allclose(t.sigma, sigma, atol=1e-12)
    np.testing.assert_allclose(t.W_dot, W_dot, rtol=1e-12, atol=1e-12)
