"""One critic per robot: Bellman residual (22), learning law (23) and the stabilising term of Section IV.

NumPy-facing API over the compiled kernel (``mj_saferl.kernel``, the paper's two models: integrator
and unicycle, both with f = 0; any other Dynamics: the generic NumPy form, ``core.generic``, which has the
paper's law (23) only); row i is robot i. Shapes: ``z (N, n)`` states, ``zt (N, n)`` the error
z~ = z - z^d, ``W (N, eta)`` the weights W^_i.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from .basis import QuadraticBasis
from .dynamics import Dynamics


LEARNING_LAWS = ("paper", "extrapolated")


@dataclass(frozen=True)
class CriticParams:
    """The critic's parameters; these defaults are the defaults of ``Config`` (config.py reads them from here;
    per-dynamics differences, e.g. the unicycle's F = 0.1 and c = 0, are config.DYNAMICS_DEFAULTS).

    alpha: learning rate alpha_i > 0; F: design parameter F_i of (23);
    stabiliser: add the Section IV term alpha/2 Upsilon dphi g g^T dK/dz with K = z~^T z~;
    stabiliser_margin: c >= 0 in Upsilon = 0 iff dK^T (f + g u^) < -c ||dK||^2 (the paper's switch is c = 0;
    c > 0 keeps learning on until K decays at the rate of the paper's Section IV assumption);
    stabiliser_switch: the control u^ that Upsilon judges on the trajectory, "applied" (21) or "goal" (20);
    learning: "paper" = (23) on the trajectory only; "extrapolated" = plus Bellman-error extrapolation
    (Kamalapurkar, Walters & Dixon 2016): the average of (22)/(23) and the stabiliser (judged on (20)) over
    extrapolation_points fixed states of the robot's own model at extrapolation_radius (m) from its own goal
    (kernel.extrapolation_set), with the learning rate alpha * extrapolation_gain; the episode loop evaluates
    extrapolation_per_step of them per control step, in turn (the cost of one more residual per robot and
    step; the average over a cycle of the P states is the full average)."""

    alpha: float = 10.0
    F: float = 0.0
    stabiliser: bool = True
    stabiliser_margin: float = 0.25
    stabiliser_switch: str = "applied"
    learning: str = "extrapolated"
    extrapolation_points: int = 8
    extrapolation_radius: float = 1.0
    extrapolation_gain: float = 8.0
    extrapolation_per_step: int = 1

    @classmethod
    def from_config(cls, cfg) -> CriticParams:
        """The critic fields of a Config (or anything with these attributes)."""
        return cls(**{f.name: getattr(cfg, f.name) for f in fields(cls)})

    def kernel_params(self, n: int, learn: bool = True) -> dict:
        """The critic's keyword arguments of ``kernel.params`` for state size n (learn False: no extrapolation,
        the weights do not move anyway)."""
        return {
            "alpha": self.alpha,
            "F": self.F,
            "stabiliser": self.stabiliser,
            "margin": self.stabiliser_margin,
            "switch_applied": self.stabiliser_switch == "applied",
            "extrapolation": self.extrapolation(n) if learn else None,
            "extrapolation_gain": self.extrapolation_gain,
            "extrapolation_per_step": self.extrapolation_per_step if learn and self.learning != "paper" else None,
        }

    def extrapolation(self, n: int):
        """The (P, 6) extrapolation states for kernel.params (state size n), or None with learning "paper"."""
        if self.learning not in LEARNING_LAWS:
            raise ValueError(f"learning: got {self.learning!r}, expected one of {LEARNING_LAWS}")
        if self.learning == "paper":
            return None
        from . import kernel

        return kernel.extrapolation_set(n, self.extrapolation_points, self.extrapolation_radius)


CRITIC_DEFAULTS = CriticParams()


@dataclass
class CriticTerms:
    """Every intermediate of one evaluation (all per robot)."""

    grad: np.ndarray  # dphi^T W, (N, n)
    e: np.ndarray  # Bellman residual (22), (N,)
    sigma: np.ndarray  # sigma_i, (N, eta)
    m: np.ndarray  # m_i = ||sigma||^2 + 1, (N,)
    upsilon: np.ndarray  # Upsilon_i in {0, 1}, (N,)
    W_dot: np.ndarray  # right-hand side of (23) + stabiliser, (N, eta)


def check_kernel_model(dyn: Dynamics, n: int) -> None:
    """The compiled kernel's critic arithmetic is written out for the paper's two models (f = 0, their own g):
    refuse any other Dynamics where only the kernel runs (SafeCriticController), rather than computing it with
    the wrong f, g. (critic_terms takes other models through core.generic.)"""
    from .dynamics import INTEGRATOR, UNICYCLE

    if dyn not in (INTEGRATOR, UNICYCLE) or dyn.n != n:
        raise ValueError(
            f"dynamics: got {dyn.name!r} (n = {dyn.n}) with a basis of n = {n}, expected the kernel's "
            "integrator or unicycle (other models run through the episode's generic path)"
        )


def critic_terms(
    basis: QuadraticBasis, params: CriticParams, dyn: Dynamics, z, zt, W, u_switch=None, goal_headings=None
) -> CriticTerms:
    """Evaluate (22), (23) and the stabiliser for every robot (``kernel.critic_terms_all``, the
    arithmetic of the episode loop's Algorithm 1), with params.learning's extrapolation terms.

    dyn: the integrator and unicycle run in the kernel (f = 0 and their g written out, both laws); any other
    Dynamics through core.generic (its own f, g; learning "paper" only, else ValueError).
    z: states (N, n) (g~(z~) = g(z)); zt: errors z~ = z - z^d; W: weights (N, eta).
    u_switch (N, m): the control that the Upsilon switch judges on the trajectory; None means the critic's
    goal controller (20) (= (21) when no neighbour is within R), whatever params.stabiliser_switch says.
    goal_headings (N,) radians: unicycle heading_mode "fixed" for the extrapolation states (None: "bearing").
    """
    from . import generic, kernel
    from .dynamics import INTEGRATOR, UNICYCLE

    z, zt, W = (np.ascontiguousarray(a, dtype=float) for a in (z, zt, W))
    use = u_switch is not None
    us = np.ascontiguousarray(u_switch if use else np.zeros((len(z), 2)), dtype=float)
    if dyn not in (INTEGRATOR, UNICYCLE):  # any other f, g: the generic (22)/(23) (the kernel's are f = 0)
        if params.learning != "paper":
            raise ValueError(
                f"learning: got {params.learning!r} for dynamics {dyn.name!r}, expected 'paper' (the "
                "generic path of other models has no extrapolation)"
            )
        u_hat = us if use else generic.control(basis, dyn, z, zt, W, np.zeros((len(z), 2)))  # (20)
        e, sigma, m, ups, W_dot = generic.terms(
            basis,
            dyn,
            z,
            zt,
            W,
            u_hat,
            float(params.alpha),
            float(params.F),
            bool(params.stabiliser),
            float(params.stabiliser_margin),
        )
        return CriticTerms(basis.grad_value(zt, W), e, sigma, m, ups, W_dot)
    gh = np.zeros(len(z)) if goal_headings is None else np.ascontiguousarray(goal_headings, dtype=float)
    P = kernel.params(
        model=kernel.INTEGRATOR if basis.n == 2 else kernel.UNICYCLE,
        heading_fixed=goal_headings is not None,
        **params.kernel_params(basis.n),
    )
    e, m, ups, sigma, W_dot = kernel.critic_terms_all(P, z, zt, W, us, use, gh)
    return CriticTerms(basis.grad_value(zt, W), e, sigma, m, ups, W_dot)


def bellman_residual(basis: QuadraticBasis, dyn: Dynamics, z, zt, W) -> np.ndarray:
    """e_i of (22), (N,)."""
    return critic_terms(basis, CriticParams(stabiliser=False, learning="paper"), dyn, z, zt, W).e
