"""One critic per robot: Bellman residual (22), learning law (23) and the stabilising term of Section IV.

NumPy-facing API over the compiled kernel (``mj_saferl.kernel``, the paper's two models: integrator
and unicycle, both with f = 0; any other Dynamics: the generic NumPy form, ``core.generic``); row i is robot i. Shapes: ``z (N, n)`` states, ``zt (N, n)`` the error
z~ = z - z^d, ``W (N, eta)`` the weights W^_i.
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
    """Evaluate (22), (23) and the stabiliser for every robot (``kernel.critic_terms_all``, the
    arithmetic of the episode loop's Algorithm 1).

    z: states (N, n) (g~(z~) = g(z)); zt: errors z~ = z - z^d; W: weights (N, eta).
    u_switch (N, m): the control that the Upsilon switch judges; None means the critic's goal controller (20).
    """
    from . import generic, kernel
    from .dynamics import INTEGRATOR, UNICYCLE

    z, zt, W = (np.ascontiguousarray(a, dtype=float) for a in (z, zt, W))
    use = u_switch is not None
    us = np.ascontiguousarray(u_switch if use else np.zeros((len(z), 2)), dtype=float)
    if dyn not in (INTEGRATOR, UNICYCLE):   # any other f, g: the generic (22)/(23) (the kernel's are f = 0)
        u_hat = us if use else generic.control(basis, dyn, z, zt, W, np.zeros((len(z), 2)))   # (20)
        e, sigma, m, ups, W_dot = generic.terms(basis, dyn, z, zt, W, u_hat, float(params.alpha), float(params.F),
                                                bool(params.stabiliser), float(params.stabiliser_margin))
        return CriticTerms(basis.grad_value(zt, W), e, sigma, m, ups, W_dot)
    P = kernel.params(model=kernel.INTEGRATOR if basis.n == 2 else kernel.UNICYCLE, alpha=params.alpha,
                      F=params.F, stabiliser=params.stabiliser, margin=params.stabiliser_margin)
    e, m, ups, sigma, W_dot = kernel.critic_terms_all(P, z, zt, W, us, use)
    return CriticTerms(basis.grad_value(zt, W), e, sigma, m, ups, W_dot)


def bellman_residual(basis: QuadraticBasis, dyn: Dynamics, z, zt, W) -> np.ndarray:
    """e_i of (22), (N,)."""
    return critic_terms(basis, CriticParams(stabiliser=False), dyn, z, zt, W).e
