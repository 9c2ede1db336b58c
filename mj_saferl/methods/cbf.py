"""CBF (:class:`CbfMethod`): decentralised safety barrier certificates (Wang, Ames & Egerstedt 2017;
the Robotarium's ``si_barrier_cert``). For each pair within R, h_ij = ||p_i - p_j||^2 - D_s^2 with
D_s = 2 (r/2 + l + buffer); the pair condition h' >= -gamma h (linear class-K, gamma =
the method option ``gamma`` in 1/s: h decays at most like e^{-gamma t}; the Robotarium's gamma h^3 has
gamma in 1/(m^4 s) and hardly acts until the pair is close) is split in halves, robot i taking

    -2 (p_i - p_j)^T u_i <= gamma h_ij / 2        for every neighbour j within R,

and solving  min ||u_i - u_nom_i||^2  s.t. those rows and ||u_i|| <= vmax  (a second-order cone:
the exact speed disc, not a box, which would allow sqrt(2) vmax diagonally), with u_nom = -k (p_i -
goal_i) saturated to vmax, k = 1 (the paper's optimal u* = -z~ of the integrator). The N QPs are
stacked into one block-diagonal conic program per call, solved by Clarabel; robots without
neighbours skip it (their solution is u_nom). Half-constraints with h >= 0 admit u = 0, so the QP
is feasible unless a pair is already inside D_s; a robot whose block is then infeasible is stopped
(u = 0) and counted in ``summary()["infeasible_stops"]``. Obstacles within R: one row each with
h_io = d_o(p_i) - D_o (the signed surface distance, D_o = r_o + l + buffer) and its gradient n (the
outward normal): -n^T u_i <= gamma h_io, the robot's whole condition (the obstacle does not move).

Options (``[method]`` table, ``--set method.KEY=VALUE``): :class:`CbfOptions`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import MethodSetup, check_range
from .planner import PlannerOptions, PointPlanner, goal_velocity
from ..core.potential import neighbour_pairs

CBF_GAIN = 1.0  # 1/s: u_nom = -k (p - goal), the paper's u* = -z~ for the integrator


@dataclass(frozen=True)
class CbfOptions(PlannerOptions):
    """The CBF filter's options: :class:`~mj_saferl.methods.planner.PlannerOptions` and the class-K gain."""

    gamma: float = 10.0  # class-K gain of the barrier condition h' >= -gamma h, 1/s

    def __post_init__(self):
        super().__post_init__()
        check_range(self, "gamma", 0.0, None, "1/s")


class CbfMethod(PointPlanner):
    """Decentralised CBF safety filter of the goal controller; see the module docstring."""

    Options = CbfOptions

    def __init__(self, setup: MethodSetup):
        super().__init__(setup)
        import clarabel
        import scipy.sparse

        self._clarabel, self._csc = clarabel, scipy.sparse.csc_matrix
        self.gamma = float(self.options.gamma)
        self.Ds = 2 * self.radius
        st = clarabel.DefaultSettings()
        st.verbose = False
        st.iterative_refinement_enable = False  # ~30 % faster on these tiny, well-scaled blocks
        st.equilibrate_enable = False
        st.presolve_enable = False  # required for data updates of a kept solver
        st.tol_gap_abs = st.tol_gap_rel = st.tol_feas = 1e-7
        self.settings = st
        self._cache = None
        self.qp_calls = self.infeasible_calls = self.infeasible_stops = 0

    def _plan(self, points, velocities, active):
        u = np.zeros_like(points)
        u[active] = goal_velocity(points[active], self.goals[active], CBF_GAIN, self.vmax)
        a, b, d = neighbour_pairs(points, self.R, active)
        # one row per (robot, neighbour): -2 (p_i - p_j)^T u_i <= gamma h_ij / 2, rows grouped by robot
        own = np.concatenate([a, b])
        G = -2.0 * (points[own] - points[np.concatenate([b, a])])
        rhs = 0.5 * self.gamma * (np.concatenate([d, d]) ** 2 - self.Ds**2)
        if self.obstacles:  # and per sensed obstacle: -n^T u_i <= gamma (d_o - D_o)
            from ..core.obstacles import sensed

            P = self.packed
            rob, obs, do, n = sensed(
                points, active, self.R, P.kind, P.geo, P.safe, P.origin, P.h, P.gx, P.gy, P.start, P.items
            )
            own, G = np.concatenate([own, rob]), np.vstack([G, -n])
            rhs = np.concatenate([rhs, self.gamma * (do - (P.safe[obs] + self.l + self.buffer))])
        if len(own) == 0:
            return u
        order = np.argsort(own, kind="stable")
        own, G, rhs = own[order], G[order], rhs[order]
        robots, block = np.unique(own, return_inverse=True)  # robots with neighbours, row -> block
        x = self._solve(G, rhs, block, u[robots])
        if x is None:  # some block is infeasible: solve robot by robot, stop the infeasible ones
            self.infeasible_calls += 1
            x = np.zeros((len(robots), 2))
            for k in range(len(robots)):
                rows = block == k
                xk = self._solve(G[rows], rhs[rows], np.zeros(rows.sum(), int), u[robots[k : k + 1]])
                if xk is None:
                    self.infeasible_stops += 1
                else:
                    x[k] = xk[0]
        u[robots] = x
        return u

    def _solve(self, G, rhs, block, unom):
        """min sum_k ||x_k - unom_k||^2  s.t.  G_row . x_block(row) <= rhs_row, ||x_k|| <= vmax (n blocks).

        Rows grouped by block (``block`` non-decreasing). Returns x (n, 2), or None if not solved.
        The sparsity depends only on the rows per block: while that stays (neighbour sets change
        rarely between 2 ms calls) the solver is kept and only its data are updated."""
        cl = self._clarabel
        n, K = len(unom), len(rhs)
        self.qp_calls += 1
        cnt = np.bincount(block, minlength=n)
        key = cnt.tobytes()
        rhs = np.concatenate([rhs, np.tile([self.vmax, 0.0, 0.0], n)])
        if self._cache is not None and self._cache[0] == key:
            _, solver, col0, col1, data = self._cache
            data[col0], data[col1] = G[:, 0], G[:, 1]
            solver.update(q=-unom.ravel(), A=data, b=rhs)
        else:
            # A: K half-plane rows, then 3 cone rows per block (s = (vmax, x, y)); CSC column by column
            nnz = np.repeat(cnt + 1, 2)  # columns 2k, 2k+1: the block's rows + one cone row
            indptr = np.concatenate([[0], np.cumsum(nnz)])
            loc = np.arange(K) - (np.cumsum(cnt) - cnt)[block]
            col0, col1 = indptr[2 * block] + loc, indptr[2 * block + 1] + loc
            indices, data = np.empty(indptr[-1], dtype=np.int64), np.empty(indptr[-1])
            indices[col0] = indices[col1] = np.arange(K)
            data[col0], data[col1] = G[:, 0], G[:, 1]
            last = indptr[1:] - 1
            indices[last] = K + 3 * np.repeat(np.arange(n), 2) + np.tile([1, 2], n)
            data[last] = -1.0
            A = self._csc((data, indices, indptr), shape=(K + 3 * n, 2 * n))
            P = self._csc((np.ones(2 * n), np.arange(2 * n), np.arange(2 * n + 1)), shape=(2 * n, 2 * n))
            cones = [cl.NonnegativeConeT(K)] + [cl.SecondOrderConeT(3)] * n
            solver = cl.DefaultSolver(P, -unom.ravel(), A, rhs, cones, self.settings)
            self._cache = (key, solver, col0, col1, data)
        sol = solver.solve()
        if sol.status not in (cl.SolverStatus.Solved, cl.SolverStatus.AlmostSolved):
            self._cache = None
            return None
        return np.asarray(sol.x).reshape(n, 2)

    def summary(self) -> dict:
        return {
            **super().summary(),
            "gamma": self.gamma,
            "barrier_distance": self.Ds,
            "class_k": "linear",
            "qp_calls": self.qp_calls,
            "infeasible_calls": self.infeasible_calls,
            "infeasible_stops": self.infeasible_stops,
        }
