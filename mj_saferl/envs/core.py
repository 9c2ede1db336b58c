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
import inspect
import time

import numpy as np
from numba.core import types as nbtypes
from numba.experimental import structref

from ..config import Config, ConfigError, resolve
from ..core import kernel
from ..core.jit import entry_point, njit
from ..experiments.compare import DEFAULTS as COMPARE_DEFAULTS
from ..experiments.compare import UNICYCLE_TURN_RATE_MAX
from ..safety.audit import NonFiniteError, check_finite

SHIELDS = (None, "guard", "critic")
_F64, _F32 = np.dtype(np.float64), np.dtype(np.float32)
NEIGHBOUR_FEATURES = 5  # per neighbour: relative position (2), relative velocity (2), valid (1)
# what an env episode uses unless given: the comparison's speed limit (and unicycle turn-rate limit), so the
# action box is finite; violations are recorded (cost), not an exception; the critic for the robots the learners
# do not drive, without the guard (the built-in robot types' default critic-sat implies it: the env's own
# shield = "guard" is the env's way to filter the commands)
ENV_DEFAULTS = {"vmax": COMPARE_DEFAULTS["vmax"], "stop_on_violation": False, "method": "critic"}
ENV_OPTIONS = ("shield", "neighbours", "cost_margin", "render_mode", "render_size", "config", "file", "copy")  # (copy:
# parallel_env's only)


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

    if isinstance(dyn, str) and get_robot(dyn).heading and "turn_rate_max" not in given:  # (resolve checks dyn)
        over["turn_rate_max"] = UNICYCLE_TURN_RATE_MAX
    rest = {k: v for k, v in fields.items() if k not in ("dynamics", "preset")}
    return resolve(dynamics=fields.get("dynamics"), preset=fields.get("preset"), file=file, **{**over, **rest})


@njit(inline="always")
def _neighbours(p, v, active, pi, pj, pd, cnt, radius, R, K, nb_d, nb_j, out, dmin):
    """The K nearest active neighbours inside R of every active robot as (dx, dy, dvx, dvy, 1) rows of out
    (N, K, 5) (relative to the robot, world frame; unused rows 0; equal distances in the order of the neighbours'
    indices) and each robot's nearest active neighbour distance within ``radius`` into dmin (N,) (inf if none).
    pi, pj, pd[:cnt]: candidate pairs (i, j, distance), a superset of the active pairs within radius (>= R) in
    any order, e.g. pairs_within(p, active, radius) or the audit's."""
    N = p.shape[0]
    for i in range(N):
        dmin[i] = np.inf
        for s in range(K):
            nb_d[i, s] = np.inf
            nb_j[i, s] = -1
    r2 = radius * radius
    for k in range(cnt):
        i, j, d = pi[k], pj[k], pd[k]
        if not (active[i] and active[j]):
            continue
        dx, dy = p[i, 0] - p[j, 0], p[i, 1] - p[j, 1]
        if dx * dx + dy * dy > r2:  # pairs_within's test: a candidate beyond radius
            continue
        dmin[i] = min(dmin[i], d)
        dmin[j] = min(dmin[j], d)
        if d > R:
            continue
        for a, b in ((i, j), (j, i)):
            if K == 0 or d > nb_d[a, K - 1] or (d == nb_d[a, K - 1] and b > nb_j[a, K - 1]):
                continue
            s = K - 1
            while s > 0 and (nb_d[a, s - 1] > d or (nb_d[a, s - 1] == d and nb_j[a, s - 1] > b)):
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


@njit(inline="always")
def _observe(P, p, th, v, active, goals, goal_th, z, pi, pj, pd, cnt, radius, K, nb_d, nb_j, nbr, dmin, obs):
    """z~ into z (N, n), the neighbour rows and nearest distances (_neighbours on the candidate pairs pi, pj,
    pd[:cnt]), and obs (N, obs_dim) float32 = [z~, (cos th, sin th) for the unicycle, K x neighbour row]."""
    kernel.error_vectors(P, p, th, goals, goal_th, z)
    n = z.shape[1]
    _neighbours(p, v, active, pi, pj, pd, cnt, radius, P.R, K, nb_d, nb_j, nbr, dmin)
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


@njit(inline="always")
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


@njit(inline="always")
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


# -- the env's hot path: one compiled call per env step ------------------------------------------
#
# The helpers of that call are inline="always": a call of a compiled function that takes the kernel's groups
# (P, M, st, C, L: ~50 arrays) costs ~0.5 us at N = 10 however little it does (the arrays' reference counts;
# kernel._read_and_arrive through a compiled call 0.63 us against 0.11 us for its work, docs/performance.md).
#
# Every array and group an env step touches lives in one numba StructRef built at reset: passing it costs one
# pointer per call, where the same ~50 arrays passed one by one cost ~15 us of unboxing per call at any N
# (and MuJoCo's ctypes mj_step another ~5 us). The arrays are shared with Python (EnvCore keeps references),
# so Python (the guard, a Python method, summary()) reads and writes the same buffers.


@structref.register
class _EnvStateType(nbtypes.StructRef):
    def preprocess_fields(self, fields):
        return tuple((name, nbtypes.unliteral(t)) for name, t in fields)


class _EnvState(structref.StructRefProxy):
    """The env step's arrays and groups (fields: _STATE_FIELDS, _new_state's arguments; what they hold:
    EnvCore.reset), for the compiled functions below."""


@njit
def _new_state(
    fn,
    P,
    M,
    rs,
    C,
    L,
    cws,
    kx,
    v,
    z,
    z0,
    rep,
    done,
    was_active,
    nb_d,
    nb_j,
    nbr,
    dmin,
    ows,
    obs,
    reward,
    cost,
    newly,
    shield_change,
    shield_acc,
    radius,
    reuse,
    K,
    cost_r,
    dt,
    reach_tol,
    removes,
    n_new,
):
    """An _EnvState, built in compiled code: numba's cache keeps this constructor, where the proxy class's own one
    (compiled at its first use in every process, never cached) took 60-100 s of the first reset of a process."""
    return _EnvState(
        fn,
        P,
        M,
        rs,
        C,
        L,
        cws,
        kx,
        v,
        z,
        z0,
        rep,
        done,
        was_active,
        nb_d,
        nb_j,
        nbr,
        dmin,
        ows,
        obs,
        reward,
        cost,
        newly,
        shield_change,
        shield_acc,
        radius,
        reuse,
        K,
        cost_r,
        dt,
        reach_tol,
        removes,
        n_new,
    )


_STATE_FIELDS = tuple(inspect.signature(_new_state.py_func).parameters)
structref.define_proxy(_EnvState, _EnvStateType, list(_STATE_FIELDS))

# codes of _pre / _post / _env_step (KERNEL_END: the kernel's FINISHED, it stepped nothing: no robot is in the
# scene, or with Config end_when_reached every robot is at its goal)
OK, UNDEFINED_PAIR, BAD_COMMAND, KERNEL_NONFINITE, BAD_STATE, STOPPED, KERNEL_END = 0, 1, 2, 3, 4, 5, 6
# shield_acc[...]: control steps shielded, robot-steps the shield changed, largest ||du||
ACC_STEPS, ACC_MODIFIED, ACC_MAX = 0, 1, 2


@njit(inline="always")
def _velocities(qvel, dx, dy, v):
    """World-frame planar velocities (N, 2) from qvel at the robots' x, y dof addresses dx, dy (N,)."""
    for i in range(v.shape[0]):
        v[i, 0], v[i, 1] = qvel[dx[i]], qvel[dy[i]]


@njit
def _observe_state(S):
    """The observation of the current state into S.obs (and S.z, S.dmin, the neighbour rows), on the candidate
    pairs of a scan of its own (pairs_within, radius S.radius)."""
    S.ows, cnt = kernel.pairs_within(S.rs.p, S.rs.active, S.radius, S.rs.p.shape[0] <= kernel.DENSE_MAX, S.ows)
    _observe_pairs(S, S.ows[1], S.ows[2], S.ows[3], cnt)


@njit(inline="always")
def _observe_after_run(S):
    """_observe_state right after kernel.run_kept's control step: on the candidate pairs of its audit at these
    positions when they cover S.radius (S.reuse: all pairs, or those within the audit's radius >= max(r, R)), which
    saves a scan; the same observation either way (_neighbours keeps the pairs within S.radius)."""
    X = S.kx
    if S.reuse and X.cnt >= 0:
        _observe_pairs(S, X.ws[1], X.ws[2], X.ws[3], X.cnt)
    else:
        _observe_state(S)


@njit(inline="always")
def _observe_pairs(S, pi, pj, pd, cnt):
    st, M = S.rs, S.M
    _velocities(M.qvel, M.dx, M.dy, S.v)
    _observe(
        S.P,
        st.p,
        st.th,
        S.v,
        st.active,
        st.goals,
        st.goal_th,
        S.z,
        pi,
        pj,
        pd,
        cnt,
        S.radius,
        S.K,
        S.nb_d,
        S.nb_j,
        S.nbr,
        S.dmin,
        S.obs,
    )


@njit(inline="always")
def _pre(S, u_in, given, all_given, critic, add_rep):
    """Before the physics: z~ at the period's start, Algorithm 1 for every robot when ``critic`` (1: always;
    2: only if a robot not in ``given`` is live: the others' commands), the critic shield's repulsion, then
    run.u from the given commands (_commands) and the critic shield's change. Returns OK, UNDEFINED_PAIR (a
    sensed pair within r: (10) is undefined there) or BAD_COMMAND (a non-finite command)."""
    st = S.rs
    S.z0[:] = S.z
    if critic == 2 and not all_given:
        critic = 0
        for i in range(given.shape[0]):
            if not given[i] and st.active[i] and not S.done[i]:
                critic = 1
                break
    if critic == 1:
        if kernel.critic_step(S.P, st, S.C, S.cws) == kernel.UNDEFINED:
            return UNDEFINED_PAIR
    if add_rep:
        kernel.repulsive_control(S.P, st, S.rep)
    if not _commands(S.P, u_in, given, all_given, S.rep, add_rep, S.done, st.active, st.u):
        return BAD_COMMAND
    if add_rep:
        _shield_account(S, True, all_given, given, S.rep)
    return OK


@njit(inline="always")
def _shield_account(S, masked, all_given, given, du):
    """S.shield_change = ||du_i|| and the totals. masked (the critic shield's repulsion as du): only the given
    (all_given or given[i]), live, unfinished robots' commands carry it; else du is the change applied."""
    n_mod, worst = 0, 0.0
    for i in range(du.shape[0]):
        h = np.hypot(du[i, 0], du[i, 1])
        if masked and (not (all_given or given[i]) or S.done[i] or not S.rs.active[i]):
            h = 0.0
        S.shield_change[i] = h
        if h > 0:
            n_mod += 1
        worst = max(worst, h)
    S.shield_acc[ACC_STEPS] += 1
    S.shield_acc[ACC_MODIFIED] += n_mod
    S.shield_acc[ACC_MAX] = max(S.shield_acc[ACC_MAX], worst)


@njit(inline="always")
def _post(S):
    """One control period of the kernel (physics, audit, log, contacts), arrivals, the observation and the
    outcome (reward, cost, newly finished) into S's buffers. Returns OK, STOPPED (a stop on violation),
    KERNEL_NONFINITE (the kernel's NONFINITE: C's BAD_* say what), BAD_STATE (non-finite after arrivals) or
    KERNEL_END (the kernel's FINISHED, nothing stepped: no robot in the scene, or end_when_reached and every robot
    at its goal; with every arrival counted in S.done the env has ended before, so this guards against a loop
    that would not advance)."""
    st, C = S.rs, S.C
    status = kernel.run_kept(C.ints[kernel.K] + 1, S.fn, S.P, S.M, st, C, S.L, S.kx)
    if status == kernel.NONFINITE:
        return KERNEL_NONFINITE
    if status == kernel.FINISHED:  # the kernel's end (logged its last row, stepped nothing)
        return KERNEL_END
    S.was_active[:] = st.active
    # the arrivals of this period's end (unicycles leave the scene; the kernel's loop does them at the next
    # period's start) with the positions the run's last physics step read (and checked); robots that stay in the
    # scene have nothing to do here
    if S.removes and not kernel._read_and_arrive(S.P, S.M, st, C, S.kx.cs):
        return BAD_STATE
    _observe_after_run(S)
    S.n_new = _outcome(
        S.z0,
        st.u,
        S.dt,
        S.dmin,
        S.cost_r,
        st.p,
        st.goals,
        S.reach_tol,
        S.removes,
        S.was_active,
        st.active,
        S.done,
        S.reward,
        S.cost,
        S.newly,
    )
    return STOPPED if status == kernel.VIOLATION else OK


@njit
def _env_step(S, u_in, given, all_given, critic, add_rep):
    """One env step in one call: _pre then _post (no Python between them: no guard, no Python method).
    Returns (code, robots finished in this period, control steps done)."""
    S.n_new = 0
    code = _pre(S, u_in, given, all_given, critic, add_rep)
    if code == OK:
        code = _post(S)
    return code, S.n_new, S.C.ints[kernel.K]


@njit
def _post_python(S):
    """_post for the Python path, with _env_step's return values."""
    S.n_new = 0
    code = _post(S)
    return code, S.n_new, S.C.ints[kernel.K]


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
            raise ConfigError(
                "vmax: the env's action box needs finite limits; expected vmax (and turn_rate_max "
                "for unicycles), got None"
            )
        if shield == "guard" and cfg.guard:
            raise ConfigError("shield: 'guard' and Config guard = true both filter the commands; expected one")
        if cfg.waypoints != "none":  # the agents choose the commands: nothing here would track the waypoints
            raise ConfigError(
                f"waypoints: got {cfg.waypoints!r}, expected 'none' in an env (the policy sets the "
                "commands; it may read the roadmap itself, mj_saferl.core.roadmap)"
            )
        if robot.kernel_model not in ("integrator", "unicycle"):
            raise ConfigError(
                f"dynamics: got {cfg.dynamics!r}, expected a robot type the compiled kernel runs "
                "(integrator, unicycle): the env steps the kernel directly"
            )
        self.cfg, self.shield, self.K, self.cost_margin = cfg, shield, int(neighbours), float(cost_margin)
        self.n = 4 if robot.kernel_model == "unicycle" else 2
        self.N = cfg.robots
        self.obs_dim = self.n + (2 if self.n == 4 else 0) + NEIGHBOUR_FEATURES * self.K
        if self.n == 4:
            self.action_low = np.array([-cfg.vmax, -cfg.turn_rate_max])
        else:
            self.action_low = np.array([-cfg.vmax, -cfg.vmax])
        self.b = None
        self._live = False  # reset() done and the episode not ended

    # -- episode ------------------------------------------------------------------------------
    def reset(self, seed: int | None = None) -> np.ndarray:
        """Start the episode of ``seed`` (default: the Config's); returns obs (N, obs_dim)."""
        from ..experiments.episode import build_episode

        t0 = time.perf_counter()
        cfg = self.cfg if seed is None else dataclasses.replace(self.cfg, seed=int(seed))
        self.episode_cfg = cfg
        self.b = b = build_episode(cfg, external=True, guard=self.shield == "guard" or cfg.guard)
        run = b.run
        run.ensure_compiled()  # a first compile says so (once per install)
        N = self.N
        self.done = np.zeros(N, dtype=bool)  # terminated: at the goal (integrator) or left the scene (unicycle)
        self.n_done = 0
        self.truncated = False
        self.ended = None  # why the whole episode ended early, or None
        self.stopped = False
        self.z = np.zeros((N, self.n))
        self.rep = np.zeros((N, 2))
        self.dmin = np.zeros(N)
        self.shield_change = np.zeros(N)
        # shield_acc: [control steps shielded, robot-steps the shield changed, largest ||du||] (ACC_*)
        self.shield_acc = np.zeros(3)
        self.wall = 0.0
        self._obs = np.zeros((N, self.obs_dim), np.float32)
        self._reward, self._cost, self._newly = np.zeros(N), np.zeros(N), np.zeros(N, dtype=bool)
        self._cost_r = cfg.safety_distance + self.cost_margin
        self._all = np.ones(N, dtype=bool)
        st, P = run.st, run.P
        K1 = max(self.K, 1)
        radius = float(max(cfg.detection_radius, self._cost_r))
        self._kx = kernel.loop_scratch(st)  # kernel.run_kept's scratch, kept across the episode's control steps
        fields = dict(
            fn=run.mj_step,
            P=P,
            M=run.M,
            rs=st,
            C=run.C,
            L=run.L,
            cws=run.ws,  # critic_step's workspace
            kx=self._kx,
            v=np.zeros((N, 2)),
            z=self.z,
            z0=np.zeros((N, self.n)),
            rep=self.rep,
            done=self.done,
            was_active=np.zeros(N, dtype=bool),
            nb_d=np.zeros((N, K1)),
            nb_j=np.zeros((N, K1), np.int64),
            nbr=np.zeros((N, self.K, NEIGHBOUR_FEATURES)),
            dmin=self.dmin,
            ows=kernel.workspace(N),
            obs=self._obs,
            reward=self._reward,
            cost=self._cost,
            newly=self._newly,
            shield_change=self.shield_change,
            shield_acc=self.shield_acc,
            radius=radius,
            # the audit's candidate pairs hold every pair within max(r, R) (all pairs up to DENSE_MAX robots)
            reuse=N <= kernel.DENSE_MAX or radius <= max(P.r, P.R),
            K=self.K,
            cost_r=float(self._cost_r),
            dt=float(b.dt),
            reach_tol=float(cfg.reach_tolerance),
            removes=self.n == 4,
            n_new=0,
        )
        self._S = S = _new_state(*(fields[f] for f in _STATE_FIELDS))
        # the compiled calls of the hot path without numba's per-call type dispatch
        u64 = np.zeros((N, 2))
        self._f_step = entry_point(_env_step, S, u64, self._all, True, 1, True)
        # and for float32 actions (the action Box's dtype: what a policy or a space sample gives), without a copy
        f32 = entry_point(_env_step, S, u64.astype(_F32), self._all, True, 1, True)
        self._f_steps = {_F64: self._f_step, _F32: f32}
        self._f_pre = entry_point(_pre, S, u64, self._all, True, 1, True)
        self._f_post = entry_point(_post_python, S)
        self._f_observe = entry_point(_observe_state, S)
        if not kernel.read_and_arrive(P, run.M, st, run.C):
            raise NonFiniteError("the start state is not finite")
        # robots that start inside their goal region have left the scene already (unicycles, Section IV-B): they
        # are finished from the start (else they would stay unfinished agents forever, and with the others gone
        # the kernel would step nothing and the episode never end)
        self.done[:] = ~run.active
        self.n_done = int(self.done.sum())
        self._ushape = (N, 2)
        self._ubuf = np.zeros((N, 2))  # the actions as float64, when they come in another dtype (advance)
        self._n_ctrl = b.n_ctrl
        self._add_rep = self.shield == "critic"
        self._critic_mode = 1 if self._add_rep else 2  # _pre's critic: always, or when robots not given are live
        # the one-call step: no guard, and every robot given or the others run by the critic in the kernel
        self._fusable = {True: b.guard is None, False: b.guard is None and b.method is None}
        self.n_new = 0
        self._live = self.n_done < N
        if not self._live:  # every robot started in its goal region: nothing to step
            self._finish()
        self.startup = time.perf_counter() - t0
        return self.observe()

    @property
    def shield_totals(self) -> dict:
        """steps: control steps shielded; modified: robot-steps the shield changed; max_change: largest ||du||."""
        a = self.shield_acc
        return {"steps": int(a[ACC_STEPS]), "modified": int(a[ACC_MODIFIED]), "max_change": float(a[ACC_MAX])}

    def observe(self) -> np.ndarray:
        """obs (N, obs_dim) float32 of the current state (rows of finished robots: their last state)."""
        self._f_observe(self._S)
        return self._obs.copy()

    def step(self, u: np.ndarray, given: np.ndarray | None = None, fused: bool = True):
        """One control period. u (N, 2): the commands of the robots in ``given`` (N,) bool (default all); the
        others are run by the Config's method (the critic (21)/(23) in the kernel, or a registered method).

        Returns (obs (N, obs_dim), reward (N,), cost (N,), terminated (N,), truncated (bool)), fresh arrays;
        rows of robots that had already finished are not meaningful. Without a guard and a Python method the
        step is one compiled call; ``fused=False`` takes the path with Python between the command and the
        physics (the guard's and Python methods' path) for every step: the same results (a test compares
        them)."""
        self.advance(u, given, fused)
        return self._obs.copy(), self._reward.copy(), self._cost.copy(), self._newly.copy(), self.truncated

    def advance(self, u: np.ndarray, given: np.ndarray | None = None, fused: bool = True) -> None:
        """:meth:`step` without its return values: the step's obs, reward, cost and terminated rows are left
        in the buffers ``_obs``, ``_reward``, ``_cost``, ``_newly`` (overwritten by the next step; the API
        views copy what they hand out), ``n_new`` robots finished in it."""
        t0 = time.perf_counter()
        if not self._live:
            raise RuntimeError(
                "step: call reset() first" if self.b is None else "step: the episode has ended; call reset()"
            )
        N = self.N
        if given is None:
            g, all_given = self._all, True
        else:
            g = np.ascontiguousarray(given, dtype=bool)
            if g.shape != (N,):
                raise ValueError(f"given: got shape {g.shape}, expected ({N},)")
            all_given = False
        fused = fused and self._fusable[all_given]
        # the compiled calls take C-ordered float64 (the one-call step float32 too: _f_steps). An (N, 2) array of
        # another dtype or layout is copied into one buffer kept for it: np.ascontiguousarray's conversion allocates
        # and costs ~2.5 us a step at N = 10, the copy ~1 us (docs/performance.md, environment step)
        f = None
        if type(u) is np.ndarray and u.shape == self._ushape:
            if u.flags.c_contiguous and (fused or u.dtype is _F64):
                f = self._f_steps.get(u.dtype)
            if f is None:
                self._ubuf[...] = u
                u, f = self._ubuf, self._f_step
        else:
            u = np.ascontiguousarray(u, dtype=np.float64)
            if u.shape != self._ushape:
                raise ValueError(f"actions: got shape {u.shape}, expected ({N}, 2)")
            f = self._f_step
        if fused:
            # Algorithm 1 for every robot when the critic shield needs dV_ii/dp_i or robots not given run the critic
            code, n_new, k = f(self._S, u, g, all_given, self._critic_mode, self._add_rep)
        else:
            code, n_new, k = self._step_python(u, g, all_given, self._add_rep)
        if code:
            if code == UNDEFINED_PAIR or code == KERNEL_END:
                # a sensed pair within r: (10) is undefined there; or the kernel's end: nobody left in the scene
                # (unicycles), or end_when_reached with every robot at its goal
                if code == UNDEFINED_PAIR:
                    self.ended = "undefined"
                else:
                    self.ended = "all_reached" if self.b.run.active.any() else "all_left"
                self._live, self.n_new = False, 0
                self._end_now()
                self.wall += time.perf_counter() - t0
                return
            if code != STOPPED:
                self._live = False
                self._raise_code(code, u, g, all_given)
            self.stopped = True  # only with Config stop_on_violation = true
            self.ended = "safety_violation"
        self.n_new = n_new
        if n_new:
            self.n_done += n_new
        if k >= self._n_ctrl:
            self.truncated = True
        if code or self.truncated or self.n_done == N:
            self._live = False
            self._finish()
        self.wall += time.perf_counter() - t0

    def _step_python(self, u, g, all_given, add_rep) -> int:
        """The env step with Python between the commands and the physics: a Python method for the robots not
        given, the sampled-data guard on every command. Same order of work as _env_step."""
        b, run, S = self.b, self.b.run, self._S
        has_others = not all_given and bool((~g & run.active & ~self.done).any())
        critic = 1 if add_rep or (has_others and b.method is None) else 0
        if has_others and b.method is not None:
            if critic and kernel.critic_step(run.P, run.st, run.C, run.ws) == kernel.UNDEFINED:
                return UNDEFINED_PAIR, 0, run.k
            critic = 0
            run.u[:] = b.method.control(
                run.time(), run.p.copy(), run.th.copy() if self.n == 4 else None, b.sim.velocities(), run.active.copy()
            )
        code = self._f_pre(S, u, g, all_given, critic, add_rep)
        if code != OK:
            return code, 0, run.k
        if b.guard is not None:  # the sampled-data guard on every command (beyond the paper)
            u_nom = run.u.copy()
            run.u[:], _ = b.guard.filter(
                run.p, run.u, run.active, velocities=b.sim.velocities(), headings=run.th if self.n == 4 else None
            )
            _shield_account(S, False, True, g, run.u - u_nom)
        return self._f_post(S)

    def _raise_code(self, code, u, g, all_given):
        run, b = self.b.run, self.b
        if code == BAD_COMMAND:
            check_finite("action", u if all_given else u[g], run.time())
            check_finite("control", run.u, run.time())
        if code == KERNEL_NONFINITE:  # (MuJoCo's instability warnings included)
            from ..experiments.episode import _raise_nonfinite

            _raise_nonfinite(run, b.dyn, b.sim)
        raise NonFiniteError(f"a non-finite state appeared at t = {run.time():.6g} s")

    def _end_now(self) -> None:
        """The episode ends before this period's physics (a sensed pair within r): the current state's obs, no
        reward, the safety cost, every robot terminated."""
        self._finish()
        self._f_observe(self._S)
        self._reward[:] = 0.0
        self._cost[:] = self.dmin <= self._cost_r
        self._newly[:] = True

    def _finish(self) -> None:
        """Let the kernel write the final log row (its last iteration) when the episode ends here."""
        run = self.b.run
        if int(run.ist[kernel.NLOG]) and run.logs["time"][int(run.ist[kernel.NLOG]) - 1] == run.time():
            return
        P = run.P
        run.P = P._replace(n_ctrl=run.k)  # this step is the last: log it, step no physics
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
            now = {
                "time": run.time(),
                "positions": run.p,
                "headings": run.th,
                "weights": run.W,
                "controls": run.u,
                "min_distance": float(np.min(self.dmin)) if self.N > 1 else np.inf,
                "max_error": float(np.max(z[run.active])) if run.active.any() else 0.0,
                "errors": z,
                "active": run.active,
            }
            log = {k: np.concatenate([v, np.asarray(now[k], dtype=v.dtype)[None]]) for k, v in log.items()}
        return EpisodeResult(self.episode_cfg, self.summary(), log)
