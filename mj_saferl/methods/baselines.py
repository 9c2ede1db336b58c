"""Baseline controllers behind the :mod:`mj_saferl.methods` interface: ORCA and a CBF safety filter.

Both plan a velocity for a single-integrator point per robot and share the helpers below:

* Goal seeking: :func:`goal_velocity`, u = -k (p - goal) saturated to ||u|| <= vmax.
* Safety disc: a robot's hull has radius r/2; each planned point gets radius
  ``r/2 + l + buffer``. ``buffer = vmax (2 tau + dt)`` (tau = the robot file's m / kv, the 5 ms velocity servo of
  the shipped models) covers what the single-integrator model leaves out: a first-order servo puts
  the robot at most tau ||v(t) - v(0)|| <= 2 tau vmax off the path of its commands, plus one control
  period of motion on a held command. At vmax = 1 m/s, dt = 2 ms: 1.2 cm per robot, so pairs keep
  their planned centres r + 2.4 cm apart.
* Unicycles (Robotarium ``si_to_uni_dyn``): the planner drives the look-ahead point
  p_l = p + l (cos th, sin th), l = ``cfg.si_projection``. For that point the unicycle is an exact
  single integrator: p_l' = v (cos th, sin th) + l w (-sin th, cos th), inverted by
  v = cos th px' + sin th py', w = (-sin th px' + cos th py') / l (:func:`si_to_unicycle`). The hull
  centre is within l of p_l, hence the l in the radius. The limits vmax, turn_rate_max are met by
  scaling (v, w) by one common factor, which keeps the direction of p_l' (a CBF's half-planes
  contain 0, so a shortened velocity still satisfies them; clipping w alone would bend it). With
  l >= vmax / turn_rate_max no scaling ever happens (||p_l'|| <= vmax gives |w| <= vmax / l).
  Inactive (arrived, removed) robots are ignored.

ORCA (:class:`OrcaMethod`): the C++ RVO2 library (PyPI ``pyrvo``). Every call writes each agent's
position and measured velocity (unicycles: of p_l, with w from the heading change since the last
call), sets the preferred velocity, runs one ``do_step`` and returns RVO2's new velocities; RVO2's
own integration of the positions is overwritten at the next call. Neighbour distance R, time
horizon ``cfg.orca_time_horizon``, max speed vmax, time step dt. Preferred velocity:
:func:`goal_velocity` with gain 1 / max(ORCA_STOP_TIME, 2 dt): full speed vmax outside
vmax * 0.05 s of the goal (25 control periods at 2 ms), proportional inside, so it stops on the goal
without overshoot (gain * tau = 0.1: the servo loop is overdamped). Inactive robots are parked far
away, one 3 R apart from the next, with zero velocity. Obstacles go to RVO2's own obstacle API
(``add_obstacle`` polygons, ``process_obstacles``): each obstacle's containing polygon grown by
r_o - r/2, so that a planned disc kept off the polygon keeps its centre r_o + l + buffer off the surface.

CBF (:class:`CbfMethod`): decentralised safety barrier certificates (Wang, Ames & Egerstedt 2017;
the Robotarium's ``si_barrier_cert``). For each pair within R, h_ij = ||p_i - p_j||^2 - D_s^2 with
D_s = 2 (r/2 + l + buffer); the pair condition h' >= -gamma h (linear class-K, gamma =
``cfg.cbf_gamma`` in 1/s: h decays at most like e^{-gamma t}; the Robotarium's gamma h^3 has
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
"""
from __future__ import annotations

import numpy as np

from . import MethodSetup
from ..core.potential import neighbour_pairs

ORCA_STOP_TIME = 0.05  # s: the preferred velocity is proportional to the goal error within vmax * this
CBF_GAIN = 1.0         # 1/s: u_nom = -k (p - goal), the paper's u* = -z~ for the integrator
PARK = 1.0e3           # m: where ORCA keeps inactive robots


def goal_velocity(points: np.ndarray, goals: np.ndarray, gain: float, vmax: float) -> np.ndarray:
    """-gain (points - goals) (N, 2), scaled down to speed <= vmax where longer."""
    u = gain * (goals - points)
    speed = np.sqrt(np.einsum("ij,ij->i", u, u))
    return u * np.minimum(1.0, vmax / np.maximum(speed, 1e-300))[:, None]


def si_to_unicycle(dp: np.ndarray, headings: np.ndarray, l: float, vmax: float,
                   turn_rate_max: float | None) -> np.ndarray:
    """(forward speed, turn rate) (N, 2) that move p + l (cos th, sin th) with velocity dp (N, 2);
    rows scaled (whole, keeping the direction of dp) to |v| <= vmax and |w| <= turn_rate_max."""
    c, s = np.cos(headings), np.sin(headings)
    v = c * dp[:, 0] + s * dp[:, 1]
    w = (c * dp[:, 1] - s * dp[:, 0]) / l
    scale = np.minimum(1.0, vmax / np.maximum(np.abs(v), 1e-300))
    if turn_rate_max is not None:
        scale = np.minimum(scale, turn_rate_max / np.maximum(np.abs(w), 1e-300))
    return np.column_stack([v * scale, w * scale])


class _PointPlanner:
    """Shared part: planned points (p or p_l), their velocities, and the map back to u."""

    def __init__(self, setup: MethodSetup):
        if setup.vmax is None:
            raise ValueError("vmax: got None, expected a speed limit in m/s for this method")
        from ..robots import get_robot

        self.unicycle = get_robot(setup.dynamics).drive == "unicycle"   # plans for p + l (cos th, sin th)
        self.l = float(setup.config.si_projection) if self.unicycle else 0.0
        self.goals = np.asarray(setup.goals, dtype=float)
        self.vmax, self.turn_rate_max = float(setup.vmax), setup.turn_rate_max
        self.R, self.dt = float(setup.R), float(setup.dt)
        tau = get_robot(setup.dynamics).servo_lag(getattr(setup.config, "robot_file", None))   # m / kv of the model
        self.buffer = self.vmax * (2 * tau + self.dt)
        self.radius = setup.r / 2 + self.l + self.buffer   # per robot, around the planned point
        self.obstacles = tuple(setup.obstacles)
        if self.obstacles:
            from ..core.obstacles import pack
            from ..scenarios import obstacle_safety_distance
            self.packed = pack(self.obstacles, obstacle_safety_distance(setup.config), self.R)
        self.calls = 0
        self._last = None   # (t, headings) of the previous call: the unicycle's turn rate

    def control(self, t, positions, headings, velocities, active):
        self.calls += 1
        p, vel = np.asarray(positions, dtype=float), np.asarray(velocities, dtype=float)
        active = np.asarray(active, dtype=bool)
        if not self.unicycle:
            return self._plan(p, vel, active)
        th = np.asarray(headings, dtype=float)
        c, s = np.cos(th), np.sin(th)
        w = np.zeros(len(th))
        if self._last is not None and t > self._last[0]:
            w = np.angle(np.exp(1j * (th - self._last[1]))) / (t - self._last[0])
        self._last = (t, th.copy())
        lat = np.column_stack([-s, c])
        dp = self._plan(p + self.l * np.column_stack([c, s]), vel + (self.l * w)[:, None] * lat, active)
        return si_to_unicycle(dp, th, self.l, self.vmax, self.turn_rate_max)

    def _plan(self, points, velocities, active) -> np.ndarray:
        raise NotImplementedError

    def summary(self) -> dict:
        return {"calls": self.calls, "agent_radius": self.radius, "buffer": self.buffer,
                "si_projection": self.l if self.unicycle else None}


class OrcaMethod(_PointPlanner):
    """ORCA (van den Berg et al. 2011) through RVO2; see the module docstring."""

    def __init__(self, setup: MethodSetup):
        super().__init__(setup)
        import pyrvo

        n = len(self.goals)
        self.tau = float(setup.config.orca_time_horizon)
        self.gain = 1.0 / max(ORCA_STOP_TIME, 2 * self.dt)
        self.sim = pyrvo.RVOSimulator(self.dt, self.R, max(n - 1, 1), self.tau, self.tau, self.radius, self.vmax)
        self.park = np.column_stack([PARK + 3 * self.R * np.arange(n), np.full(n, PARK)])
        for i in range(n):
            self.sim.add_agent(tuple(self.park[i]))
        if self.obstacles:
            from ..core.obstacles import polygon
            for o, r_o in zip(self.obstacles, self.packed.safe):
                self.sim.add_obstacle(polygon(o, inflate=max(0.0, r_o - setup.r / 2)))
            self.sim.process_obstacles()

    def _plan(self, points, velocities, active):
        pref = goal_velocity(points, self.goals, self.gain, self.vmax)
        pos = np.where(active[:, None], points, self.park).tolist()
        vel = np.where(active[:, None], velocities, 0.0).tolist()
        pref = np.where(active[:, None], pref, 0.0).tolist()
        sim = self.sim
        for i in range(len(pos)):
            sim.set_agent_position(i, pos[i])
            sim.set_agent_velocity(i, vel[i])
            sim.set_agent_pref_velocity(i, pref[i])
        sim.do_step()
        u = np.array([sim.get_agent_velocity(i).to_tuple() for i in range(len(pos))])
        u[~active] = 0.0
        return u

    def summary(self) -> dict:
        return {**super().summary(), "time_horizon": self.tau, "neighbour_distance": self.R,
                "preferred_velocity_gain": self.gain}


class CbfMethod(_PointPlanner):
    """Decentralised CBF safety filter of the goal controller; see the module docstring."""

    def __init__(self, setup: MethodSetup):
        super().__init__(setup)
        import clarabel
        import scipy.sparse

        self._clarabel, self._csc = clarabel, scipy.sparse.csc_matrix
        self.gamma = float(setup.config.cbf_gamma)
        self.Ds = 2 * self.radius
        st = clarabel.DefaultSettings()
        st.verbose = False
        st.iterative_refinement_enable = False   # ~30 % faster on these tiny, well-scaled blocks
        st.equilibrate_enable = False
        st.presolve_enable = False               # required for data updates of a kept solver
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
        rhs = 0.5 * self.gamma * (np.concatenate([d, d]) ** 2 - self.Ds ** 2)
        if self.obstacles:   # and per sensed obstacle: -n^T u_i <= gamma (d_o - D_o)
            from ..core.obstacles import sensed
            P = self.packed
            rob, obs, do, n = sensed(points, active, self.R, P.kind, P.geo, P.safe, P.origin, P.h, P.gx, P.gy,
                                     P.start, P.items)
            own, G = np.concatenate([own, rob]), np.vstack([G, -n])
            rhs = np.concatenate([rhs, self.gamma * (do - (P.safe[obs] + self.l + self.buffer))])
        if len(own) == 0:
            return u
        order = np.argsort(own, kind="stable")
        own, G, rhs = own[order], G[order], rhs[order]
        robots, block = np.unique(own, return_inverse=True)   # robots with neighbours, row -> block
        x = self._solve(G, rhs, block, u[robots])
        if x is None:   # some block is infeasible: solve robot by robot, stop the infeasible ones
            self.infeasible_calls += 1
            x = np.zeros((len(robots), 2))
            for k in range(len(robots)):
                rows = block == k
                xk = self._solve(G[rows], rhs[rows], np.zeros(rows.sum(), int), u[robots[k:k + 1]])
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
            nnz = np.repeat(cnt + 1, 2)                 # columns 2k, 2k+1: the block's rows + one cone row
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
        return {**super().summary(), "gamma": self.gamma, "barrier_distance": self.Ds, "class_k": "linear",
                "qp_calls": self.qp_calls, "infeasible_calls": self.infeasible_calls,
                "infeasible_stops": self.infeasible_stops}
