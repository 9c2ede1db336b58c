"""One critic per robot: Bellman residual (22), learning law (23) and the stabilising term of Section IV.

Pure numpy, vectorised: row i is robot i. Shapes: ``zt (N, n)`` the error z~ = z - z^d,
``W (N, eta)`` the weights W^_i, ``f (N, n)``, ``g (N, n, m)``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .basis import QuadraticBasis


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


def critic_terms(basis: QuadraticBasis, params: CriticParams, zt, W, f, g, u_switch=None) -> CriticTerms:
    """Evaluate (22), (23) and the stabiliser. u_switch (N, m): the control that the Upsilon switch
    judges; None means the critic's own goal controller (20)."""
    J = basis.dphi(zt)                                   # (N, eta, n)
    grad = np.einsum("nkj,nk->nj", J, W)                 # dphi^T W
    G = np.einsum("nim,njm->nij", g, g)                  # g g^T, (N, n, n)
    Ggrad = np.einsum("nij,nj->ni", G, grad)
    # (22): e = ||z~||^2 - 1/4 W^T dphi g g^T dphi^T W + W^T dphi f
    e = np.einsum("ni,ni->n", zt, zt) - 0.25 * np.einsum("ni,ni->n", grad, Ggrad) + np.einsum("ni,ni->n", grad, f)
    # sigma = dphi (f - 1/2 g g^T dphi^T W);  m = ||sigma||^2 + 1
    sigma = np.einsum("nkj,nj->nk", J, f - 0.5 * Ggrad)
    m = np.einsum("nk,nk->n", sigma, sigma) + 1.0
    # (23): W' = -alpha (sigma/m)/m e - alpha F W
    W_dot = -params.alpha * sigma * (e / m**2)[:, None] - params.alpha * params.F * W
    upsilon = np.zeros(len(zt))
    if params.stabiliser:
        dK = 2.0 * zt                                    # K = z~^T z~
        u_hat = -0.5 * np.einsum("nim,ni->nm", g, grad) if u_switch is None else u_switch  # (20) or applied
        zdot = f + np.einsum("nim,nm->ni", g, u_hat)
        decay = np.einsum("ni,ni->n", dK, zdot) + params.stabiliser_margin * np.einsum("ni,ni->n", dK, dK)
        upsilon = (decay >= 0).astype(float)             # Upsilon = 0 iff dK^T(f+g u^) < -c ||dK||^2
        # Section IV: + alpha/2 Upsilon dphi g g^T dK/dz
        W_dot = W_dot + 0.5 * params.alpha * upsilon[:, None] * np.einsum("nkj,nji,ni->nk", J, G, dK)
    return CriticTerms(grad, e, sigma, m, upsilon, W_dot)


def bellman_residual(basis: QuadraticBasis, zt, W, f, g) -> np.ndarray:
    """e_i of (22), (N,)."""
    return critic_terms(basis, CriticParams(stabiliser=False), zt, W, f, g).e
