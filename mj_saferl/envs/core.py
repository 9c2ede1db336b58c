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
    if dyn == "unicycle" and "turn_rate_max" not in given:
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
        if cfg.vmax is None or (cfg.dynamics == "unicycle" and cfg.turn_rate_max is None):
            raise ConfigError("vmax: the env's action box needs finite limits; expected vmax (and turn_rate_max "
                              "for unicycles), got None")
        if shield == "guard" and cfg.guard:
            raise ConfigError("shield: 'guard' and Config guard = true both filter the commands; expected one")
        self.cfg, self.shield, self.K, self.cost_margin = cfg, shield, int(neighbours), float(cost_margin)
        self.n = 4 if cfg.dynamics == "unicycle" else 2
        self.N = cfg.robots
        self.obs_dim = self.n + (2 if self.n == 4 else 0) + NEIGHBOUR_FEATURES * self.K
        if cfg.dynamics == "unicycle":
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
        if not run.arrivals():
            raise NonFiniteError("the start state is not finite")
        self.startup = time.perf_counter() - t0
        return self.observe()

    def observe(self) -> np.ndarray:
        """obs (N, obs_dim) float32 of the current state (rows of finished robots: their last state)."""
        run, cfg = self.b.run, self.cfg
        kernel.error_vectors(self.n, run.p, run.th, run.goals, run.goal_th, cfg.heading_mode == "fixed", self.z)
        radius = max(cfg.detection_radius, cfg.safety_distance + self.cost_margin)
        self._ws, cnt = kernel.pairs_within(run.p, run.active, radius, self.N <= kernel.DENSE_MAX, self._ws)
        v = self.b.sim.velocities()
        _neighbours(run.p, v, run.active, self._ws[1], self._ws[2], self._ws[3], cnt, cfg.detection_radius, self.K,
                    self._nb_d, self._nb_j, self._nbr, self.dmin)
        parts = [self.z]
        if self.n == 4:
            parts += [np.cos(run.th)[:, None], np.sin(run.th)[:, None]]
        parts.append(self._nbr.reshape(self.N, -1))
        return np.concatenate(parts, axis=1).astype(np.float32)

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
        given = np.ones(N, dtype=bool) if given is None else np.asarray(given, dtype=bool)
        u = np.asarray(u, dtype=float)
        if u.shape != (N, 2):
            raise ValueError(f"actions: got shape {u.shape}, expected ({N}, 2)")
        check_finite("action", u[given], run.time())
        z0 = self.z.copy()                                   # z~ at the start of the period (the running cost's)
        others = ~given & run.active & ~self.done
        need_critic = self.shield == "critic" or (others.any() and b.method is None)
        if need_critic:   # Algorithm 1 for every robot: (23) on W^_i, (21) into run.u, dV_ii/dp_i into run.gV
            if kernel.critic_step(*run.critic_args) == kernel.UNDEFINED:
                self.ended = "undefined"   # a sensed pair within r: (10) is undefined there
                return self._end_now(z0)
        if others.any() and b.method is not None:
            run.u[:] = b.method.control(run.time(), run.p.copy(), run.th.copy() if self.n == 4 else None,
                                        b.sim.velocities(), run.active.copy())
        if self.shield == "critic":
            kernel.repulsive_control(self.n, run.p, run.th, run.goals, run.goal_th, cfg.heading_mode == "fixed",
                                     run.gV, run.active, self.rep)
            run.u[given] = u[given] + self.rep[given]        # the learner's command plus (21)'s repulsion
        else:
            run.u[given] = u[given]
        run.u[self.done | ~run.active] = 0.0                 # finished robots hold still (unicycles left the scene)
        kernel.limit(run.u, self.n, run.prm[kernel.VMAX], run.prm[kernel.WMAX])
        check_finite("control", run.u, run.time())
        self.shield_change[:] = 0.0
        if b.guard is not None:   # the sampled-data guard on every command (beyond the paper)
            u_nom = run.u.copy()
            run.u[:], _ = b.guard.filter(run.p, run.u, run.active, velocities=b.sim.velocities(),
                                         headings=run.th if self.n == 4 else None)
            self.shield_change[:] = np.hypot(*(run.u - u_nom).T)
        elif self.shield == "critic":
            self.shield_change[:] = np.where(given & run.active, np.hypot(*self.rep.T), 0.0)
        if self.shield is not None:
            st = self.shield_totals
            st["steps"] += 1
            st["modified"] += int(np.count_nonzero(self.shield_change > 0))
            st["max_change"] = max(st["max_change"], float(self.shield_change.max()))
        status = run.run(run.k + 1)
        bad = b.sim.diverged()
        if bad:
            raise NonFiniteError(f"MuJoCo reported an unstable simulation ({bad}) by t = {run.time():.6g} s")
        if status == kernel.NONFINITE:
            from ..experiments.episode import _raise_nonfinite

            _raise_nonfinite(run, b.dyn, b.sim)
        if status == kernel.VIOLATION:   # only with Config stop_on_violation = true
            self.stopped = True
            self.ended = "safety_violation"
        was_active = run.active.copy()
        if not run.arrivals():
            raise NonFiniteError(f"a non-finite state appeared at t = {run.time():.6g} s")
        obs = self.observe()
        reward = self._reward(z0, run.u)
        cost = (self.dmin <= cfg.safety_distance + self.cost_margin).astype(float)
        newly = ~self.done & (was_active & ~run.active if self.n == 4 else
                              np.hypot(*(run.p - run.goals).T) <= cfg.reach_tolerance)
        self.done |= newly
        if run.k >= b.n_ctrl:
            self.truncated = True
        if self.ended is not None or self.truncated or self.done.all():
            self._finish()
        self.wall += time.perf_counter() - t0
        return obs, reward, cost, newly.copy(), self.truncated

    def _reward(self, z0: np.ndarray, u: np.ndarray) -> np.ndarray:
        """-(||z~_i||^2 + ||u_i||^2) dt: the paper's running cost (Q = I, R = I) over one control period."""
        return -(np.einsum("ij,ij->i", z0, z0) + np.einsum("ij,ij->i", u, u)) * self.b.dt

    def _end_now(self, z0):
        self._finish()
        obs = self.observe()
        return obs, np.zeros(self.N), (self.dmin <= self.cfg.safety_distance + self.cost_margin).astype(float), \
            np.ones(self.N, dtype=bool), False

    def _finish(self) -> None:
        """Let the kernel write the final log row (its last iteration) when the episode ends here."""
        run = self.b.run
        if int(run.ist[kernel.NLOG]) and run.logs["time"][int(run.ist[kernel.NLOG]) - 1] == run.time():
            return
        fl = run.fl
        n_ctrl = fl[kernel.N_CTRL]
        fl[kernel.N_CTRL] = run.k                 # this step is the last: log it, step no physics
        run.run(run.k + 1)
        fl[kernel.N_CTRL] = n_ctrl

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
