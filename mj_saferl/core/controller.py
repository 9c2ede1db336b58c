"""Algorithm 1 for every robot at once: sense neighbours inside R, update W^_i by (23), apply (21).

No simulator: the NumPy-facing form of ``kernel.critic_step``. Robot i's update and control use only its
own state z_i, its own weights W^_i and the positions of robots j with ||p_i - p_j|| <= R.
"""

from __future__ import annotations

import numpy as np

from . import kernel
from .basis import QuadraticBasis
from .critic import CriticParams, check_kernel_model
from .dynamics import Dynamics
from .potential import undefined_error

HEADING_MODES = ("bearing", "fixed")


class SafeCriticController:
    """The paper's distributed safe critic controller for N robots of one dynamics.

    goals: (N, 2) metres, the p_i^d. W0: (N, eta) initial weights. R, r: detection radius and
    safety distance (metres). heading_mode (unicycle only; the paper leaves q_i^d open):
    ``"bearing"`` sets theta_i^d to the bearing from p_i to its goal at every step,
    ``"fixed"`` uses the constant ``goal_headings`` (N,) radians.
    switch_on_applied: the stabiliser's Upsilon judges the applied control (21) (True) or the
    critic's goal controller (20) (False); the paper writes u^_i and leaves which one open
    (None: params.stabiliser_switch). params.learning "extrapolated" adds Bellman-error extrapolation.
    """

    def __init__(
        self,
        dynamics: Dynamics,
        goals,
        W0,
        R: float,
        r: float,
        params: CriticParams,
        heading_mode: str = "bearing",
        goal_headings=None,
        switch_on_applied: bool | None = None,
    ):
        self.dynamics = dynamics
        self.basis = QuadraticBasis(dynamics.n)
        self.goals = np.array(goals, dtype=float)
        self.W = np.array(W0, dtype=float)
        N = len(self.goals)
        if self.W.shape != (N, self.basis.eta):
            raise ValueError(f"W0: got shape {self.W.shape}, expected {(N, self.basis.eta)}")
        self.R, self.r, self.params = float(R), float(r), params
        check_kernel_model(dynamics, self.basis.n)
        if switch_on_applied is None:
            switch_on_applied = params.stabiliser_switch == "applied"
        self.switch_on_applied = switch_on_applied
        params.extrapolation(dynamics.n)  # checks params.learning before the first step
        self._steps = 0
        if heading_mode not in HEADING_MODES:
            raise ValueError(f"heading_mode: got {heading_mode!r}, expected one of {HEADING_MODES}")
        self.heading_mode = heading_mode
        if dynamics.n == 4 and heading_mode == "fixed":
            if goal_headings is None:
                raise ValueError("goal_headings: required (N,) radians with heading_mode 'fixed'")
            self.goal_headings = np.asarray(goal_headings, dtype=float)
        self.last_potential = np.zeros(N)

    def step(self, z: np.ndarray, active: np.ndarray, dt: float) -> np.ndarray:
        """One control period: returns u (N, m); inactive rows get 0 and keep their weights.

        Runs ``kernel.critic_step``, the function the episode loop runs every control period."""
        N, n = len(self.goals), self.dynamics.n
        z = np.asarray(z, dtype=float)
        p = np.ascontiguousarray(z[:, :2])
        th = np.arctan2(z[:, 3], z[:, 2]) if n == 4 else np.zeros(N)
        P = self.params
        kw = P.kernel_params(n)
        kw["switch_applied"] = self.switch_on_applied
        KP = kernel.params(
            model=kernel.INTEGRATOR if n == 2 else kernel.UNICYCLE,
            R=self.R,
            r=self.r,
            heading_fixed=self.heading_mode == "fixed",
            learn=True,
            dt=dt,
            **kw,
        )
        C = kernel.counters()
        C.ints[kernel.K] = self._steps  # selects this step's extrapolation states (in turn)
        self._steps += 1
        gh = self.goal_headings if hasattr(self, "goal_headings") else None
        st = kernel.robot_state(
            goals=self.goals,
            W=self.W,
            goal_th=gh,
            active=np.asarray(active, dtype=bool),
            p=p,
            th=np.ascontiguousarray(th, dtype=float),
        )
        status = kernel.critic_step(KP, st, C, kernel.workspace(N))
        if status == kernel.UNDEFINED:
            raise undefined_error(C.ints, C.floats, self.r)
        self.last_potential = st.V
        return st.u
