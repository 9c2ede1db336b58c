"""One critic per robot: Bellman residual (22), learning law (23) and the stabilising term of Section IV.

Pure numpy, vectorised: row i is robot i. Shapes: ``z (N, n)`` states, ``zt (N, n)`` the error
z~ = z - z^d, ``W (N, eta)`` the weights W^_i. The Jacobian dphi (N, eta, n) and g (N, n, m) are
never formed: ``basis.grad_value``/``basis.jvp`` and ``dyn.g_mul``/``dyn.gT_mul`` apply them.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .basis import QuadraticBasis
from .dynamics import Dynamics


@dataclass(frozen=True)
class CriticParams:
    """alpha: learning rate alpha_i > 0; F: design parameter F_i of (23);
    stabiliser: add the Section IV term alpha/2 Upsilon dphi g g^T dK/dz with K = z~^T z~;
    stabiliser_margin: c >= 0 in Upsilon = 0 iff dK^T (f + g u^) < -c ||dK||^2 (the paper's switch is c = 0;
    c > 0 keeps learning on until K decays at the rate of the paper's Section IV assumption)."""

    alpha: float = 0.001
    F: float = 0.0
    stabiliser: bool = True
    stabiliser_margin: float = 0.0


@dataclass
class CriticTerms:
    """Every intermediate of one evaluation (all per robot)."""

    grad: np.ndarray      # dphi^T W, (N, n)
    e: np.ndarray         # Bellman residual (22), (N,)
    sigma: np.ndarray     # sigma_i, (N, eta)
    m: np.ndarray         # m_i = ||sigma||^2 + 1, (N,)
    upsilon: np.ndarray   # Upsilon_i in {0, 1}, (N,)
    W_dot: np.ndarray     # right-hand side of (23) + stabiliser, (N, eta)


def critic_terms(basis: QuadraticBasis, params: CriticParams, dyn: Dynamics, z, zt, W,
                 u_switch=None) -> CriticTerms:
    """Evaluate (22), (23) and the stabiliser for every robot.

    z: states (N, n) (g~(z~) = g(z)); zt: errors z~ = z - z^d; W: weights (N, eta).
    u_switch (N, m): the control that the Upsilon switch judges; None means the critic's goal controller (20).
    """
    f = dyn.f(z)
    grad = basis.grad_value(zt, W)                       # dphi^T W
    gT_grad = dyn.gT_mul(z, grad)                        # g^T dphi^T W
    G_grad = dyn.g_mul(z, gT_grad)                       # g g^T dphi^T W
    # (22): e = ||z~||^2 - 1/4 W^T dphi g g^T dphi^T W + W^T dphi f
    e = _dot(zt, zt) - 0.25 * _dot(gT_grad, gT_grad) + _dot(grad, f)
    # sigma = dphi (f - 1/2 g g^T dphi^T W);  m = ||sigma||^2 + 1
    sigma = basis.jvp(zt, f - 0.5 * G_grad)
    m = _dot(sigma, sigma) + 1.0
    # (23): W' = -alpha (sigma/m)/m e - alpha F W
    W_dot = -params.alpha * sigma * (e / m**2)[:, None] - params.alpha * params.F * W
    upsilon = np.zeros(len(zt))
    if params.stabiliser:
        dK = 2.0 * zt                                    # K = z~^T z~
        u_hat = -0.5 * gT_grad if u_switch is None else u_switch  # (20), or the applied control
        zdot = f + dyn.g_mul(z, u_hat)
        decay = _dot(dK, zdot) + params.stabiliser_margin * _dot(dK, dK)
        upsilon = (decay >= 0).astype(float)             # Upsilon = 0 iff dK^T(f+g u^) < -c ||dK||^2
        # Section IV: + alpha/2 Upsilon dphi g g^T dK/dz
        W_dot = W_dot + 0.5 * params.alpha * upsilon[:, None] * basis.jvp(zt, dyn.gg_mul(z, dK))
    return CriticTerms(grad, e, sigma, m, upsilon, W_dot)


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise dot product, (N,)."""
    return np.einsum("ni,ni->n", a, b)


def bellman_residual(basis: QuadraticBasis, dyn: Dynamics, z, zt, W) -> np.ndarray:
    """e_i of (22), (N,)."""
    return critic_terms(basis, CriticParams(stabiliser=False), dyn, z, zt, W).e
