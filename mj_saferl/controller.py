"""Algorithm 1 for every robot at once: sense neighbours inside R, update W^_i by (23), apply (21).

Pure numpy; no simulator. Robot i's update and control use only its own state z_i, its own
weights W^_i and the positions of robots j with ||p_i - p_j|| <= R.
"""
from __future__ import annotations

import numpy as np

from .basis import QuadraticBasis
from .critic import CriticParams, CriticTerms, critic_terms
from .dynamics import Dynamics
from .potential import neighbour_pairs, potential_and_gradient

HEADING_MODES = ("bearing", "fixed")


class SafeCriticController:
    """The paper's distributed safe critic controller for N robots of one dynamics.

    goals: (N, 2) metres, the p_i^d. W0: (N, eta) initial weights. R, r: detection radius and
    safety distance (metres). heading_mode (unicycle only; the paper leaves q_i^d open):
    ``"bearing"`` sets theta_i^d to the bearing from p_i to its goal at every step,
    ``"fixed"`` uses the constant ``goal_headings`` (N,) radians.
    switch_on_applied: the stabiliser's Upsilon judges the applied control (21) (True) or the
    critic's goal controller (20) (False); the paper writes u^_i and leaves which one open.
    """

    def __init__(self, dynamics: Dynamics, goals, W0, R: float, r: float, params: CriticParams,
                 heading_mode: str = "bearing", goal_headings=None, switch_on_applied: bool = True):
        self.dynamics = dynamics
        self.basis = QuadraticBasis(dynamics.n)
        self.goals = np.array(goals, dtype=float)
        self.W = np.array(W0, dtype=float)
        N = len(self.goals)
        if self.W.shape != (N, self.basis.eta):
            raise ValueError(f"W0: got shape {self.W.shape}, expected {(N, self.basis.eta)}")
        self.R, self.r, self.params = float(R), float(r), params
        self.switch_on_applied = switch_on_applied
        if heading_mode not in HEADING_MODES:
            raise ValueError(f"heading_mode: got {heading_mode!r}, expected one of {HEADING_MODES}")
        self.heading_mode = heading_mode
        if dynamics.n == 4 and heading_mode == "fixed":
            if goal_headings is None:
                raise ValueError("goal_headings: required (N,) radians with heading_mode 'fixed'")
            self.goal_headings = np.asarray(goal_headings, dtype=float)
        self.last: CriticTerms | None = None
        self.last_potential = np.zeros(N)

    def desired(self, z: np.ndarray) -> np.ndarray:
        """z_i^d, (N, n)."""
        if self.dynamics.n == 2:
            return self.goals
        if self.heading_mode == "bearing":
            dp = self.goals - z[:, :2]
            th = np.arctan2(dp[:, 1], dp[:, 0])
        else:
            th = self.goal_headings
        return np.column_stack([self.goals, np.cos(th), np.sin(th)])

    def step(self, z: np.ndarray, active: np.ndarray, dt: float) -> np.ndarray:
        """One control period: returns u (N, m); inactive rows get 0 and keep their weights."""
        dyn, basis = self.dynamics, self.basis
        p = z[:, :2]
        zt = z - self.desired(z)                                # z~ = z - z^d
        pairs = neighbour_pairs(p, self.R, active)               # Algorithm 1, line 2
        self.last_potential, gradV = potential_and_gradient(p, self.R, self.r, active, pairs)
        u_switch = self._control(z, zt, gradV) if self.switch_on_applied else None
        terms = critic_terms(basis, self.params, dyn, z, zt, self.W, u_switch)
        a = active.astype(float)[:, None]
        self.W = self.W + dt * a * terms.W_dot                    # line 3: Euler step of (23)
        u = self._control(z, zt, gradV) * a                      # line 4
        self.last = terms
        return u

    def _control(self, z, zt, gradV):
        """(21): u = -1/2 g^T (dphi^T W^ + dV_ii/dz~)."""
        grad = self.basis.grad_value(zt, self.W)
        grad[:, :2] += gradV                                     # V_ii depends on the position part only
        return -0.5 * self.dynamics.gT_mul(z, grad)
