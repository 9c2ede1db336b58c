"""The stepping core shared by the PettingZoo and Gymnasium views: one control period of the episode kernel
with commands from outside, and the per-robot observation, reward, cost and end flags.

No pettingzoo or gymnasium import here: :mod:`mj_saferl.envs.parallel` and :mod:`mj_saferl.envs.single`
wrap this in the two APIs. The episode is built by :func:`mj_saferl.experiments.episode.build_episode` and
advanced by the kernel's external mode (exactly one control step with the given u per call), so the audit
(centre and swept distance of every pair, every physics step), MuJoCo's contact count and the log are the
same ground truth as ``mj-saferl run``; :meth:`EnvCore.summary` gives summary.json's fields so far.
"""
from __future__ import annotations

import dataclasses
import time

import numba as nb
import numpy as np

from ..config import Config, ConfigError, resolve
from ..core import kernel
from ..experiments.compare import DEFAULTS as COMPARE_DEFAULTS
from ..experiments.compare import UNICYCLE_TURN_RATE_MAX
from ..safety.audit import NonFiniteError, check_finite

SHIELDS = (None, "guard", "critic")
NEIGHBOUR_FEATURES = 5   # per neighbour: relative position (2), relative velocity (2), valid (1)
# what an env episode uses unless given: the comparison's speed limit (and unicycle turn-rate limit), so the
# action box is finite; violations are recorded (cost), not an exception
ENV_DEFAULTS = {"vmax": COMPARE_DEFAULTS["vmax"], "stop_on_violation": False}
ENV_OPTIONS = ("shield", "neighbours", "cost_margin", "render_mode", "render_size", "config", "file")


def env_config(config: Config | None = None, file=None, **fields) -> Config:
    """The episode Config of an env: ``config`` (a Config) or ``file`` (TOML) and Config fields on top, with
    the env defaults (:data:`ENV_DEFAULTS`; unicycle turn_rate_max) where nothing set them."""
    if config is not None:
        if not isinstance(config, Config):
            raise ConfigError(f"config: got {type(config).__name__}, expected a mj_saferl Config")
        cfg = dataclasses.replace(config, **fields) if fields else config
        from ..config import validate

        validate(cfg)
        return cfg
    from ..config import PRESETS, load_toml

    given = {**(load_toml(file) if file is not None else {}), **{k: v for k, v in fields.items() if v is not None}}
    preset = given.get("preset")
    dyn = given.get("dynamics") or (PRESETS.get(preset, {}).get("dynamics") if preset else None) or "integrator"
    over = {k: v for k, v in ENV_DEFAULTS.items() if k not in given}
    from ..robots import get_robot

    if isinstance(dyn, str) and get_robot(dyn).heading and "turn_rate_max" not in given:   # (resolve checks dyn)
        over["turn_rate_max"] = UNICYCLE_TURN_RATE_MAX
    rest = {k: v for k, v in fields.items() if k not in ("dynamics", "preset")}
    return resolve(dynamics=fields.get("dynamics"), preset=fields.get("preset"), file=file, **{**over, **rest})


@nb.njit(cache=True)
def _neighbours(p, v, active, pi, pj, pd, cnt, R, K, nb_d, nb_j, out, dmin):
    """The K nearest active neighbours inside R of every active robot as (dx, dy, dvx, dvy, 1) rows of out
    (N, K, 5) (relative to the robot, world frame; unused rows 0) and each robot's nearest active
    neighbour distance over the candidate pairs into dmin (N,) (inf if none)."""
    N = p.shape[0]
    for i in range(N):
        dmin[i] = np.inf
        for s in range(K):
            nb_d[i, s] = np.inf
            nb_j[i, s] = -1
    for k in range(cnt):
        i, j, d = pi[k], pj[k], pd[k]
        if not (active[i] and active[j]):
            continue
        dmin[i] = min(dmin[i], d)
        dmin[j] = min(dmin[j], d)
        if d > R:
            continue
        for a, b in ((i, j), (j, i)):
            if K == 0 or d >= nb_d[a, K - 1]:
                continue
            s = K - 1
            while s > 0 and nb_d[a, s - 1] > d:
                nb_d[a, s], nb_j[a, s] = nb_d[a, s - 1], nb_j[a, s - 1]
                s -= 1
            nb_d[a, s], nb_j[a, s] = d, b
    out[:] = 0.0
    for i in range(N):
        if not active[i]:
            continue
        for s in range(K):
            j = nb_j[i, s]
            if j < 0:
                break
            out[i, s, 0], out[i, s, 1] = p[j, 0] - p[i, 0], p[j, 1] - p[i, 1]
            out[i, s, 2], out[i, s, 3] = v[j, 0] - v[i, 0], v[j, 1] - v[i, 1]
            out[i, s, 4] = 1.0


def entry_point(dispatcher, *args):
    """The compiled function of a numba dispatcher for these arguments' types, called without numba's
    per-call type dispatch (a few microseconds per argument; the env calls the same kernel functions with
    the same arrays every step). Falls back to the dispatcher itself."""
    try:
        sig = tuple(dispatcher.typeof_pyval(a) for a in args)
        if sig not in dispatcher.overloads:
            dispatcher.compile(sig)
        return dispatcher.overloads[sig].entry_point
    except Exception:   # any numba internals that differ: the ordinary (slower) call is still right
        return dispatcher


@nb.njit(cache=True)
def _observe(P, p, th, v, active, goals, goal_th, z, ws, radius, K, nb_d, nb_j, nbr, dmin, obs):
    """z~ into z (N, n), the neighbour rows and nearest distances (_neighbours), and obs (N, obs_dim) float32
    = [z~, (cos th, sin th) for the unicycle, K x neighbour row]. Returns the (possibly grown) workspace."""
    kernel.error_vectors(P, p, th, goals, goal_th, z)
    n = z.shape[1]
    R = P.R
    ws, cnt = kernel.pairs_within(p, active, radius, p.shape[0] <= kernel.DENSE_MAX, ws)
    _neighbours(p, v, active, ws[1], ws[2], ws[3], cnt, R, K, nb_d, nb_j, nbr, dmin)
    N = p.shape[0]
    for i in range(N):
        c = 0
        for a in range(n):
            obs[i, c] = z[i, a]
            c += 1
        if n == 4:
            obs[i, c], obs[i, c + 1] = np.cos(th[i]), np.sin(th[i])
            c += 2
        for s in range(K):
            for f in range(5):
                obs[i, c] = nbr[i, s, f]
                c += 1
    return ws


@nb.njit(cache=True)
def _commands(P, u_in, given, all_given, rep, add_rep, done, active, u):
    """run.u from the given commands (+ the critic shield's repulsion), finished robots held at 0, the robots'
    limits; returns False if a given command or the result is not finite."""
    ok = True
    for i in range(u.shape[0]):
        if all_given or given[i]:
            for c in range(2):
                ok = ok and np.isfinite(u_in[i, c])
                u[i, c] = u_in[i, c] + rep[i, c] if add_rep else u_in[i, c]
        if done[i] or not active[i]:
            u[i, 0] = u[i, 1] = 0.0
    kernel.limit(P, u)
    for i in range(u.shape[0]):
        ok = ok and np.isfinite(u[i, 0]) and np.isfinite(u[i, 1])
    return ok


@nb.njit(cache=True)
def _outcome(z0, u, dt, dmin, cost_r, p, goals, reach_tol, removes, was_active, active, done, reward, cost, newly):
    """reward -(||z~_i||^2 + ||u_i||^2) dt (the paper's running cost, Q = R = I, z~ at the period's start), the
    safety cost (1 when the nearest neighbour is within cost_r) and the robots that finished in this period
    (unicycle: left the scene on arrival; integrator: within reach_tol of the goal). Returns how many."""
    k = 0
    for i in range(u.shape[0]):
        e = 0.0
        for a in range(z0.shape[1]):
            e += z0[i, a] * z0[i, a]
        reward[i] = -(e + u[i, 0] * u[i, 0] + u[i, 1] * u[i, 1]) * dt
        cost[i] = 1.0 if dmin[i] <= cost_r else 0.0
        if removes:
            f = was_active[i] and not active[i]
        else:
            f = (p[i, 0] - goals[i, 0]) ** 2 + (p[i, 1] - goals[i, 1]) ** 2 <= reach_tol * reach_tol
        newly[i] = f and not done[i]
        if newly[i]:
            done[i] = True
            k += 1
    return k


class EnvCore:
    """One episode stepped one control period at a time with commands from outside.

    cfg: the episode's Config (see :func:`env_config`); shield: None, "guard" (the sampled-data guard filters
    every command, :mod:`mj_saferl.safety.guard`) or "critic" (the potential's part of the paper's control
    (21), -1/2 g^T dV_ii/dz~, is added to the given command); neighbours: K, the neighbours in an observation;
    cost_margin: the safety cost is 1 when a neighbour is within r + cost_margin.

    Arrays are one row per robot. obs (N, obs_dim) float32: z~_i (2 integrator, 4 unicycle), the unicycle's
    heading (cos, sin), then K x (relative position, relative velocity, valid) of its nearest neighbours inside R.
    """

    def __init__(self, cfg: Config, shield: str | None = None, neighbours: int = 4, cost_margin: float = 0.0):
        if shield not in SHIELDS:
            raise ConfigError(f"shield: got {shield!r}, expected one of {SHIELDS}")
        if isinstance(neighbours, bool) or not isinstance(neighbours, (int, np.integer)) or neighbours < 0:
            raise ConfigError(f"neighbours: got {neighbours!r}, expected an integer >= 0")
        if not (isinstance(cost_margin, (int, float)) and np.isfinite(cost_margin) and cost_margin >= 0):
            raise ConfigError(f"cost_margin: got {cost_margin!r}, expected a finite number >= 0 m")
        from ..robots import get_robot

        robot = get_robot(cfg.dynamics)
        if cfg.vmax is None or (robot.heading and cfg.turn_rate_max is None):
            raise ConfigError("vmax: the env's action box needs finite limits; expected vmax (and turn_rate_max "
                              "for unicycles), got None")
        if shield == "guard" and cfg.guard:
            raise ConfigError("shield: 'guard' and Config guard = true both filter the commands; expected one")
        if cfg.waypoints != "none":   # the agents choose the commands: nothing here would track the waypoints
            raise ConfigError(f"waypoints: got {cfg.waypoints!r}, expected 'none' in an env (the policy sets the "
                              "commands; it may read the roadmap itself, mj_saferl.core.roadmap)")
        if robot.kernel_model not in ("integrator", "unicycle"):
            raise ConfigError(f"dynamics: got {cfg.dynamics!r}, expected a robot type the compiled kernel runs "
                              "(integrator, unicycle): the env steps the kernel directly")
        self.cfg, self.shield, self.K, self.cost_margin = cfg, shield, int(neighbours), float(cost_margin)
        self.n = 4 if robot.kernel_model == "unicycle" else 2
        self.N = cfg.robots
        self.obs_dim = self.n + (2 if self.n == 4 else 0) + NEIGHBOUR_FEATURES * self.K
        if self.n == 4:
            self.action_low = np.array([-cfg.vmax, -cfg.turn_rate_max])
        else:
            self.action_low = np.array([-cfg.vmax, -cfg.vmax])
        self.b = None

    # -- episode ------------------------------------------------------------------------------
    def reset(self, seed: int | None = None) -> np.ndarray:
        """Start the episode of ``seed`` (default: the Config's); returns obs (N, obs_dim)."""
        from ..experiments.episode import build_episode

        t0 = time.perf_counter()
        cfg = self.cfg if seed is None else dataclasses.replace(self.cfg, seed=int(seed))
        self.episode_cfg = cfg
        self.b = b = build_episode(cfg, external=True, guard=self.shield == "guard" or cfg.guard)
        run = b.run
        run.ensure_compiled()   # a first compile says so (once per install)
        N = self.N
        self.done = np.zeros(N, dtype=bool)        # terminated: at the goal (integrator) or left the scene (unicycle)
        self.truncated = False
        self.ended = None                          # why the whole episode ended early, or None
        self.stopped = False
        self.z = np.zeros((N, self.n))
        self.rep = np.zeros((N, 2))
        self.u_given = np.zeros((N, 2))
        self._nb_d, self._nb_j = np.zeros((N, max(self.K, 1))), np.zeros((N, max(self.K, 1)), np.int64)
        self._nbr = np.zeros((N, self.K, NEIGHBOUR_FEATURES))
        self.dmin = np.zeros(N)
        self._ws = kernel.workspace(N)
        self.shield_change = np.zeros(N)
        # steps: control steps shielded; modified: robot-steps the shield changed; max_change: largest ||du||
        self.shield_totals = {"steps": 0, "modified": 0, "max_change": 0.0}
        self.wall = 0.0
        self._obs = np.zeros((N, self.obs_dim), np.float32)
        self._z0, self._was_active, self._any_done = np.zeros((N, self.n)), np.zeros(N, dtype=bool), False
        self._cost_r = cfg.safety_distance + self.cost_margin
        self._heading_fixed = cfg.heading_mode == "fixed"
        self._radius = max(cfg.detection_radius, cfg.safety_distance + self.cost_margin)
        st, P = run.st, run.P
        self._run_args = (run.mj_step, P, run.M, st, run.C, run.L)
        self._arrive_args = (P, run.M, st, run.C)
        self._critic_args = (P, st, run.C, run.ws)
        # the kernel functions of the hot path, called without numba's per-call dispatch (same arrays every step)
        self._f_run = entry_point(kernel.run, run.k, *self._run_args)
        self._f_arrive = entry_point(kernel.read_and_arrive, *self._arrive_args)
        self._f_critic = entry_point(kernel.critic_step, *self._critic_args)
        self._f_rep = entry_point(kernel.repulsive_control, P, st, self.rep)
        self._all = np.ones(N, dtype=bool)
        self._f_commands = entry_point(_commands, P, self.u_given, self._all, True, self.rep, False, self.done,
                                       st.active, st.u)
        self._f_outcome = entry_point(_outcome, self._z0, st.u, b.dt, self.dmin, self._cost_r, st.p, st.goals,
                                      float(cfg.reach_tolerance), self.n == 4, self._was_active, st.active,
                                      self.done, np.empty(N), np.empty(N), np.empty(N, dtype=bool))
        self._f_observe = entry_point(_observe, P, st.p, st.th, b.sim.velocities(), st.active, st.goals,
                                      st.goal_th, self.z, self._ws, self._radius, self.K, self._nb_d, self._nb_j,
                                      self._nbr, self.dmin, self._obs)
        if not self._f_arrive(*self._arrive_args):
            raise NonFiniteError("the start state is not finite")
        self.startup = time.perf_counter() - t0
        return self.observe()

    def observe(self) -> np.ndarray:
        """obs (N, obs_dim) float32 of the current state (rows of finished robots: their last state)."""
        run = self.b.run
        st = run.st
        self._ws = self._f_observe(run.P, st.p, st.th, self.b.sim.velocities(), st.active, st.goals, st.goal_th,
                                   self.z, self._ws, self._radius, self.K, self._nb_d, self._nb_j, self._nbr,
                                   self.dmin, self._obs)
        return self._obs.copy()

    def step(self, u: np.ndarray, given: np.ndarray | None = None):
        """One control period. u (N, 2): the commands of the robots in ``given`` (N,) bool (default all); the
        others are run by the Config's method (the critic (21)/(23) in the kernel, or a registered method).

        Returns (obs (N, obs_dim), reward (N,), cost (N,), terminated (N,), truncated (bool)); rows of robots
        that had already finished are not meaningful."""
        b, run, cfg = self.b, self.b.run, self.cfg
        if b is None:
            raise RuntimeError("step: call reset() first")
        if self.ended is not None or self.truncated or self.done.all():
            raise RuntimeError("step: the episode has ended; call reset()")
        t0 = time.perf_counter()
        N = self.N
        u = np.ascontiguousarray(u, dtype=np.float64)   # the compiled calls take C-ordered float64 / bool
        if u.shape != (N, 2):
            raise ValueError(f"actions: got shape {u.shape}, expected ({N}, 2)")
        if given is not None:
            given = np.ascontiguousarray(given, dtype=bool)
            if given.shape != (N,):
                raise ValueError(f"given: got shape {given.shape}, expected ({N},)")
        np.copyto(self._z0, self.z)                          # z~ at the start of the period (the running cost's)
        others = None if given is None else ~given & run.active & ~self.done
        has_others = others is not None and others.any()
        if self.shield == "critic" or (has_others and b.method is None):
            # Algorithm 1 for every robot: (23) on W^_i, (21) into run.u, dV_ii/dp_i into run.gV
            if self._f_critic(*self._critic_args) == kernel.UNDEFINED:
                self.ended = "undefined"   # a sensed pair within r: (10) is undefined there
                return self._end_now()
        if has_others and b.method is not None:
            run.u[:] = b.method.control(run.time(), run.p.copy(), run.th.copy() if self.n == 4 else None,
                                        b.sim.velocities(), run.active.copy())
        if self.shield == "critic":
            self._f_rep(run.P, run.st, self.rep)
        if not self._f_commands(run.P, u, self._all if given is None else given, given is None, self.rep,
                                self.shield == "critic", self.done, run.active, run.u):
            check_finite("action", u if given is None else u[given], run.time())
            check_finite("control", run.u, run.time())
        if b.guard is not None:   # the sampled-data guard on every command (beyond the paper)
            u_nom = run.u.copy()
            run.u[:], _ = b.guard.filter(run.p, run.u, run.active, velocities=b.sim.velocities(),
                                         headings=run.th if self.n == 4 else None)
            self.shield_change[:] = np.hypot(*(run.u - u_nom).T)
        elif self.shield == "critic":
            self.shield_change[:] = np.hypot(*self.rep.T)
            if given is not None:
                self.shield_change[~given] = 0.0
        if self.shield is not None:
            st = self.shield_totals
            st["steps"] += 1
            st["modified"] += int(np.count_nonzero(self.shield_change > 0))
            st["max_change"] = max(st["max_change"], float(self.shield_change.max()))
        status = self._f_run(run.k + 1, *self._run_args)         # one control period: physics, audit, log, contacts
        if status == kernel.NONFINITE:                        # (MuJoCo's instability warnings included)
            from ..experiments.episode import _raise_nonfinite

            _raise_nonfinite(run, b.dyn, b.sim)
        if status == kernel.VIOLATION:   # only with Config stop_on_violation = true
            self.stopped = True
            self.ended = "safety_violation"
        np.copyto(self._was_active, run.active)
        if not self._f_arrive(*self._arrive_args):         # unicycles inside their goal region leave the scene
            raise NonFiniteError(f"a non-finite state appeared at t = {run.time():.6g} s")
        obs = self.observe()
        reward, cost, newly = np.empty(N), np.empty(N), np.empty(N, dtype=bool)
        if self._f_outcome(self._z0, run.u, b.dt, self.dmin, self._cost_r, run.p, run.st.goals, cfg.reach_tolerance,
                           self.n == 4, self._was_active, run.active, self.done, reward, cost, newly):
            self._any_done = True
        if run.k >= b.n_ctrl:
            self.truncated = True
        if self.ended is not None or self.truncated or self.done.all():
            self._finish()
        self.wall += time.perf_counter() - t0
        return obs, reward, cost, newly, self.truncated

    def _end_now(self):
        self._finish()
        obs = self.observe()
        return obs, np.zeros(self.N), (self.dmin <= self._cost_r).astype(float), np.ones(self.N, dtype=bool), False

    def _finish(self) -> None:
        """Let the kernel write the final log row (its last iteration) when the episode ends here."""
        run = self.b.run
        if int(run.ist[kernel.NLOG]) and run.logs["time"][int(run.ist[kernel.NLOG]) - 1] == run.time():
            return
        P = run.P
        run.P = P._replace(n_ctrl=run.k)          # this step is the last: log it, step no physics
        try:
            run.run(run.k + 1)
        finally:
            run.P = P

    # -- ground truth ---------------------------------------------------------------------------
    def summary(self) -> dict:
        """summary.json's fields for the episode so far (audit, contacts, arrivals, guard, method), plus
        ``shield`` (how often and how much the shield changed the commands) and ``env_wall_seconds``."""
        from ..experiments.episode import episode_log, episode_summary

        b = self.b
        s = episode_summary(b, episode_log(b.run, self.n == 4), self.stopped, self.wall, self.startup)
        s["shield"] = None if self.shield is None else {"kind": self.shield, **self.shield_totals}
        s["env_ended"] = self.ended
        return s

    def log(self) -> dict:
        from ..experiments.episode import episode_log

        return episode_log(self.b.run, self.n == 4)

    def result(self):
        """The episode so far as an EpisodeResult (for the renderer and figures): the log plus a row of the
        current state when it is newer than the last logged one."""
        from ..experiments.episode import EpisodeResult

        run = self.b.run
        log = {k: np.array(v) for k, v in self.log().items()}
        if not len(log["time"]) or log["time"][-1] < run.time():
            z = np.sqrt(np.einsum("ij,ij->i", self.z, self.z))
            now = {"time": run.time(), "positions": run.p, "headings": run.th, "weights": run.W, "controls": run.u,
                   "min_distance": float(np.min(self.dmin)) if self.N > 1 else np.inf,
                   "max_error": float(np.max(z[run.active])) if run.active.any() else 0.0, "errors": z,
                   "active": run.active}
            log = {k: np.concatenate([v, np.asarray(now[k], dtype=v.dtype)[None]]) for k, v in log.items()}
        return EpisodeResult(self.episode_cfg, self.summary(), log)
