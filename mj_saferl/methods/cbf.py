"""CBF (:class:`CbfMethod`): safety barrier certificates (Wang, Ames & Egerstedt 2017; the Robotarium's
``si_barrier_cert``). For each sensed pair, h_ij = ||p_i - p_j||^2 - D_s^2 with D_s = 2 (r/2 + l + buffer)
(or the option ``barrier_distance``, not less), and the pair condition

    -2 (p_i - p_j)^T (u_i - u_j) <= alpha(h_ij),    alpha(h) = gamma h (``class_k = "linear"``, gamma in 1/s:
                                                    h decays at most like e^{-gamma t}) or gamma h^3
                                                    (``"cubic"``, the Robotarium's, gamma in 1/(m^4 s))

on the goal controller u_nom = -k (p_i - goal_i) (k = the option ``gain``, 1/s: the paper's u* = -z~ of the
integrator at k = 1) saturated to the option ``nominal_speed`` (default vmax):

* ``joint = true`` (the default; centralised, the form the Robotarium ships in ``si_barrier_cert``): one QP
  over every robot that senses anything, min sum_i ||u_i - u_nom_i||^2 s.t. every sensed pair's row on
  u_i - u_j, the obstacle rows and ||u_i|| <= vmax. The joint solution can let one robot of a pair yield more
  than the other, which resolves symmetric swaps (5/5 of the Robotarium's home swap, both dynamics,
  docs/comparison.md). A centralised filter: it needs every robot's state and nominal in one place.
* ``joint = false`` (decentralised, Wang, Ames & Egerstedt 2017's split): robot i takes half of each of its
  pair conditions, -2 (p_i - p_j)^T u_i <= alpha(h_ij) / 2 for every sensed neighbour j, and solves its own
  min ||u_i - u_nom_i||^2 s.t. those rows and ||u_i|| <= vmax. The N QPs are stacked into one block-diagonal
  conic program per call. Symmetric swaps deadlock under this split (robots meet at the centre and stop:
  0/5 of the Robotarium's home swap, 0/100 of the N = 10 antipodal swaps, docs/comparison.md).

The speed limit is the exact disc (a second-order cone; a box would allow sqrt(2) vmax diagonally). Solved by
Clarabel; robots without neighbours skip it (their solution is u_nom). Rows with h >= 0 admit u = 0, so the QP
is feasible unless a pair is already inside D_s; then the joint QP falls back to the decentralised one, where a
robot whose block is infeasible is stopped (u = 0) and counted in ``summary()["infeasible_stops"]``. Obstacles:
one row each, -n^T u_i <= alpha_o(h_io) with h_io = d_o(p_i) - D_o (the signed surface distance, D_o = r_o + l
+ buffer) and its gradient n (the outward normal): alpha_o(h) = gamma h (linear) or 0.4 gamma h^3 (cubic: the
Robotarium's boundary rows), the robot's whole condition (the obstacle does not move).

Sensing: a planned point p_l is within l of its hull centre (unicycles; l = 0 for integrators), so pairs are
taken among planned points within R - 2 l, obstacles within R - l: every pair and obstacle used is within R
of the robot's centre, what a sensor of range R sees. Rows left out (beyond that range) must be inactive for
any commands within vmax, 4 rho vmax <= alpha(rho^2 - D_s^2) at rho = R - 2 l (and vmax <= alpha_o at R - l -
D_o): else the configuration is refused with a line saying so.

Options (``[method]`` table, ``--set method.KEY=VALUE``): :class:`CbfOptions`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import MethodSetup, check_range
from .planner import PlannerOptions, PointPlanner, goal_velocity
from ..core.potential import neighbour_pairs

CBF_GAIN = 1.0  # 1/s: u_nom = -k (p - goal), the paper's u* = -z~ for the integrator
CLASS_K = ("linear", "cubic")
WALL_SHARE = 0.4  # cubic: the obstacle rows' gain is 0.4 gamma (the Robotarium's boundary rows)


@dataclass(frozen=True)
class CbfOptions(PlannerOptions):
    """The CBF filter's options: :class:`~mj_saferl.methods.planner.PlannerOptions`, the class-K function of the
    barrier condition, centralised or not, and the goal controller it filters."""

    gamma: float = 10.0  # gain of the class-K function alpha: 1/s (linear) or 1/(m^4 s) (cubic)
    class_k: str = "linear"  # alpha(h) = gamma h ("linear") or gamma h^3 ("cubic", the Robotarium's)
    joint: bool = True  # one QP over all robots on u_i - u_j (centralised, the Robotarium's) or one per robot
    gain: float = CBF_GAIN  # goal controller u_nom = -gain (p - goal), 1/s
    nominal_speed: float | None = None  # u_nom saturated to this, m/s (None: vmax; at most vmax)
    barrier_distance: float | None = None  # D_s, m (None: 2 (r/2 + l + buffer), also its least value)

    def __post_init__(self):
        super().__post_init__()
        check_range(self, "gamma", 0.0, None, "1/s")  # (1/(m^4 s) when cubic)
        if self.class_k not in CLASS_K:
            raise ValueError(f"class_k: got {self.class_k!r}, expected one of {', '.join(CLASS_K)}")
        check_range(self, "gain", 0.0, None, "1/s")
        if self.nominal_speed is not None:
            check_range(self, "nominal_speed", 0.0, None, "m/s")
        if self.barrier_distance is not None:
            check_range(self, "barrier_distance", 0.0, None, "m")


class CbfMethod(PointPlanner):
    """Safety-barrier-certificate filter of the goal controller; see the module docstring."""

    Options = CbfOptions

    def __init__(self, setup: MethodSetup):
        super().__init__(setup)
        import clarabel
        import scipy.sparse

        from ..config import ConfigError

        o = self.options
        self._clarabel, self._sparse, self._csc = clarabel, scipy.sparse, scipy.sparse.csc_matrix
        self.gamma, self.cubic, self.joint = float(o.gamma), o.class_k == "cubic", bool(o.joint)
        self.gain = float(o.gain)
        self.nominal_speed = self.vmax if o.nominal_speed is None else float(o.nominal_speed)
        if self.nominal_speed > self.vmax:
            raise ConfigError(
                f"method.nominal_speed: got {self.nominal_speed!r}, expected at most vmax = {self.vmax:g} m/s"
            )
        least = 2 * self.radius
        self.Ds = least if o.barrier_distance is None else float(o.barrier_distance)
        if self.Ds < least:
            raise ConfigError(
                f"method.barrier_distance: got {self.Ds!r}, expected at least 2 (r/2 + l + buffer) = {least:.4g} m "
                "(the hulls of the planned discs)"
            )
        # what a sensor of range R around the hull centre sees of the planned points (within l of it)
        self.pair_range, self.obstacle_range = self.R - 2 * self.l, self.R - self.l
        rho = self.pair_range
        if not rho > self.Ds:
            raise ConfigError(
                f"detection_radius: got R = {self.R:g} m, expected R - 2 l = {rho:.4g} m > cbf's barrier distance "
                f"D_s = {self.Ds:.4g} m (it must sense every pair it keeps apart)"
            )
        if not 4 * rho * self.vmax <= self._alpha(rho**2 - self.Ds**2):
            raise ConfigError(
                f"detection_radius: got R = {self.R:g} m, but cbf leaves out pairs beyond R - 2 l = {rho:.4g} m "
                f"whose barrier rows are active at vmax = {self.vmax:g} m/s (needs 4 rho vmax <= alpha(rho^2 - "
                f"D_s^2), D_s = {self.Ds:.4g} m); expected a larger R or gamma, or a lower vmax"
            )
        if self.obstacles:
            D_o = float(np.max(self.packed.safe)) + self.l + self.buffer
            if not self.vmax <= self._alpha_o(self.obstacle_range - D_o):
                raise ConfigError(
                    f"detection_radius: got R = {self.R:g} m, but cbf leaves out obstacles beyond R - l = "
                    f"{self.obstacle_range:.4g} m whose rows are active at vmax = {self.vmax:g} m/s; expected a "
                    "larger R or gamma, or a lower vmax"
                )
        st = clarabel.DefaultSettings()
        st.verbose = False
        st.iterative_refinement_enable = False  # ~30 % faster on these tiny, well-scaled blocks
        st.equilibrate_enable = False
        st.presolve_enable = False  # required for data updates of a kept solver
        st.tol_gap_abs = st.tol_gap_rel = st.tol_feas = 1e-7
        self.settings = st
        self._cache = self._joint_cache = None
        self.qp_calls = self.infeasible_calls = self.infeasible_stops = self.joint_fallbacks = 0
        self.joint_builds = 0  # joint solvers built (the others: data updates of the kept one)

    def _alpha(self, h):
        """The class-K function of the pair rows: gamma h or gamma h^3."""
        return self.gamma * h**3 if self.cubic else self.gamma * h

    def _alpha_o(self, h):
        """The class-K function of the obstacle rows: gamma h or 0.4 gamma h^3."""
        return WALL_SHARE * self.gamma * h**3 if self.cubic else self.gamma * h

    def _plan(self, points, velocities, active):
        u = np.zeros_like(points)
        u[active] = goal_velocity(points[active], self.goals[active], self.gain, self.nominal_speed)
        a, b, d = neighbour_pairs(points, self.pair_range, active)
        h = d**2 - self.Ds**2
        rob = obs_rhs = n = None
        if self.obstacles:  # per sensed obstacle: -n^T u_i <= alpha_o(d_o - D_o)
            from ..core.obstacles import sensed

            P = self.packed
            rob, obs, do, n = sensed(
                points, active, self.obstacle_range, P.kind, P.geo, P.safe, P.origin, P.h, P.gx, P.gy, P.start, P.items
            )
            obs_rhs = self._alpha_o(do - (P.safe[obs] + self.l + self.buffer))
        if len(a) == 0 and (rob is None or len(rob) == 0):
            return u
        if self.joint:
            x = self._solve_joint(points, a, b, self._alpha(h), rob, n, obs_rhs, u)
            if x is not None:
                return x
            self.joint_fallbacks += 1
        # one row per (robot, neighbour): -2 (p_i - p_j)^T u_i <= alpha(h_ij) / 2, rows grouped by robot
        own = np.concatenate([a, b])
        G = -2.0 * (points[own] - points[np.concatenate([b, a])])
        rhs = 0.5 * np.concatenate([self._alpha(h)] * 2)
        if rob is not None:
            own, G, rhs = np.concatenate([own, rob]), np.vstack([G, -n]), np.concatenate([rhs, obs_rhs])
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

    def _solve_joint(self, points, a, b, pair_rhs, rob, n, obs_rhs, unom):
        """The centralised QP: min sum_k ||x_k - unom_k||^2 over the robots with rows, s.t. -2 d_ab^T (x_a - x_b)
        <= alpha(h_ab) per pair, -n^T x_i <= alpha_o per obstacle row, ||x_k|| <= vmax. Returns u (N, 2) (the
        others: unom) or None if not solved.

        The sparsity depends only on the sensed pairs and obstacle rows: while those stay (they change rarely
        between 10 ms calls) the solver is kept and only its data (A's values, q, b) are updated, which solves
        the same problem as a new solver (tests/test_cbf_joint_cache.py)."""
        cl = self._clarabel
        self.qp_calls += 1
        rob = np.zeros(0, np.int64) if rob is None else rob
        key = (a.tobytes(), b.tobytes(), rob.tobytes())
        dab = points[a] - points[b]
        # A's values: pairs (4 entries each), obstacles (2 each), then the cone rows (-1 on x, y of each robot)
        head = np.concatenate([np.column_stack([-2 * dab, 2 * dab]).ravel(), (-n).ravel() if len(rob) else []])
        if self._joint_cache is not None and self._joint_cache[0] == key:
            _, solver, order, robots, cone_b = self._joint_cache
            val = np.concatenate([head, -np.ones(2 * len(robots))])
            rhs = np.concatenate([pair_rhs, obs_rhs if len(rob) else [], cone_b])
            solver.update(q=-unom[robots].ravel(), A=val[order], b=rhs)
        else:
            robots = np.unique(np.concatenate([a, b, rob]))
            col = np.full(len(points), -1)
            col[robots] = np.arange(len(robots))
            m, K = len(robots), len(a) + len(rob)
            # rows: pairs, obstacles, then 3 cone rows per robot (s = (vmax, x, y)); entries in A's value order
            pr, orow = np.arange(len(a)), len(a) + np.arange(len(rob))
            cone = K + 3 * np.arange(m)
            ri = np.concatenate([np.repeat(pr, 4), np.repeat(orow, 2), cone + 1, cone + 2])
            ci = np.concatenate(
                [
                    np.column_stack([2 * col[a], 2 * col[a] + 1, 2 * col[b], 2 * col[b] + 1]).ravel(),
                    np.column_stack([2 * col[rob], 2 * col[rob] + 1]).ravel(),
                    2 * np.arange(m),
                    2 * np.arange(m) + 1,
                ]
            )
            val = np.concatenate([head, -np.ones(2 * m)])
            order = np.lexsort((ri, ci))  # CSC: column by column, rows ascending (no duplicates)
            indptr = np.concatenate([[0], np.cumsum(np.bincount(ci, minlength=2 * m))])
            A = self._csc((val[order], ri[order], indptr), shape=(K + 3 * m, 2 * m))
            cone_b = np.tile([self.vmax, 0.0, 0.0], m)
            rhs = np.concatenate([pair_rhs, obs_rhs if len(rob) else [], cone_b])
            P = self._csc((np.ones(2 * m), np.arange(2 * m), np.arange(2 * m + 1)), shape=(2 * m, 2 * m))
            cones = ([cl.NonnegativeConeT(K)] if K else []) + [cl.SecondOrderConeT(3)] * m
            solver = cl.DefaultSolver(P, -unom[robots].ravel(), A, rhs, cones, self.settings)
            self.joint_builds += 1
            self._joint_cache = (key, solver, order, robots, cone_b)
        sol = solver.solve()
        if sol.status not in (cl.SolverStatus.Solved, cl.SolverStatus.AlmostSolved):
            self._joint_cache = None
            return None
        u = unom.copy()
        u[robots] = np.asarray(sol.x).reshape(len(robots), 2)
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
            self._cache = self._joint_cache = None
            return None
        return np.asarray(sol.x).reshape(n, 2)

    def summary(self) -> dict:
        return {
            **super().summary(),
            "gamma": self.gamma,
            "barrier_distance": self.Ds,
            "class_k": "cubic" if self.cubic else "linear",
            "joint": self.joint,
            "nominal_gain": self.gain,
            "nominal_speed": self.nominal_speed,
            "pair_range": self.pair_range,
            "joint_fallbacks": self.joint_fallbacks,
            "joint_solver_builds": self.joint_builds,
            "qp_calls": self.qp_calls,
            "infeasible_calls": self.infeasible_calls,
            "infeasible_stops": self.infeasible_stops,
        }
