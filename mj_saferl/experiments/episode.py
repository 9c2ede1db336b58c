"""The episode loop: scenario + MuJoCo + Algorithm 1 -> recorded trajectory, summary and run directory."""

from __future__ import annotations

import shutil
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core import kernel
from ..safety.audit import NonFiniteError, SafetyViolation, check_finite
from ..core.basis import QuadraticBasis
from ..core import generic
from ..core.critic import CriticParams
from ..robots import get_robot
from ..safety.guard import SafetyGuard, check_step_size
from ..methods import KERNEL_METHODS, MethodSetup, make_method
from ..core.potential import PotentialUndefined, undefined_error
from ..config import Config, ConfigError, to_toml
from ..scenarios import make_episode
from ..artefacts import dumps
from .outdir import finish_out, prepare_out


@dataclass
class EpisodeResult:
    """summary: the summary.json dict; log: the log.npz arrays; out: the run directory (or None)."""

    config: Config
    summary: dict
    log: dict
    out: Path | None = None


def _prepare_out(out: Path, overwrite: bool) -> Path:
    """Check the output directory before anything runs; return the temporary directory to fill
    (beside ``out``, never ``out`` itself; see :mod:`mj_saferl.experiments.outdir`)."""
    return prepare_out(out, overwrite)


def _finish_out(tmp: Path, out: Path, overwrite: bool = False) -> None:
    finish_out(tmp, out, overwrite)


def run_episode(
    config: Config,
    out: str | Path | None = None,
    overwrite: bool = False,
    progress: bool | None = None,
    live=None,
    reuse: bool = False,
) -> EpisodeResult:
    """Run one episode of ``config``; if ``out`` is given, write the run directory there.

    The directory is filled under a temporary name and renamed when complete, so it is either
    complete or absent. Every physics step is audited (centre and swept distance of every pair);
    with ``config.stop_on_violation`` the first violation ends the episode, the run directory is
    written with ``status = "safety_violation"`` and :class:`SafetyViolation` is raised (its
    ``result`` attribute holds the recorded run). Non-finite state, control or weights raise
    :class:`NonFiniteError` naming the robot, a pair within r at a control step (with
    ``stop_on_violation = false``) raises :class:`PotentialUndefined`; both carry ``result`` too, and the
    run directory is written with ``status`` "non_finite" / "potential_undefined" (see :data:`STATUSES`).
    progress: show a progress bar (default: when stderr is a terminal and the run is long). live: called as
    ``live(sim, t)`` about 30 times per simulated second (e.g. :class:`mj_saferl.viz.viewer.LiveView`);
    returning False stops the calls, not the episode. reuse: take the compiled MuJoCo scene of an earlier episode
    of this process with the same shape (:class:`mj_saferl.sim.Sim`'s ``reuse``; the same results as a fresh
    build); only where one episode runs at a time, e.g. a campaign worker.
    """
    t_start = time.perf_counter()
    tmp = _prepare_out(Path(out), overwrite) if out is not None else None
    try:
        result, sim, stopped = _simulate(config, progress, t_start, live, reuse)
        if tmp is not None:
            _write(result, sim, tmp)
            _finish_out(tmp, Path(out), overwrite)
            result.out = Path(out)
        if stopped is not None:
            stopped.result = result  # the recorded run up to the stop (written with its status, see STATUSES)
            raise stopped
        return result
    except BaseException:
        if tmp is not None and tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
        raise


def log_samples(n_ctrl: int, log_every: int) -> int:
    """Rows preallocated for the log of n_ctrl control steps logged every log_every."""
    return n_ctrl // log_every + 2


def log_bytes(N: int, n: int, eta: int, samples: int) -> int:
    """Bytes of the preallocated log (the arrays of _Run.logs) for N robots of state size n."""
    per = 8 + N * 2 * 8 + (N * 8 if n == 4 else 0) + N * eta * 4 + N * 2 * 4 + 8 + 8 + N * 4 + N * 1
    return samples * per


_MJ_STEP: list = []  # MuJoCo's mj_step through ctypes, looked up once per process


def _mj_step():
    if not _MJ_STEP:
        _MJ_STEP.append(kernel.mj_step_function())
    return _MJ_STEP[0]


_ENSURED: set = set()  # (Params variant class, has_heading, external) whose kernel functions this process has


class _Run:
    """The typed groups of one episode that mj_saferl.core.kernel.run reads and writes (see its docstring):
    Params from the Config, MjViews from the Sim, the RobotState, Counters and Logs."""

    def __init__(
        self,
        cfg: Config,
        sim,
        ep,
        robot,
        substeps: int,
        n_ctrl: int,
        log_every: int,
        external: bool,
        obstacles=None,
        guard: SafetyGuard | None = None,
    ):
        N, n, eta = cfg.robots, robot.dynamics.n, robot.basis_size
        self.robot, self.basis = robot, QuadraticBasis(n)
        model = {"integrator": kernel.INTEGRATOR, "unicycle": kernel.UNICYCLE}.get(robot.kernel_model, kernel.GENERIC)
        learn = cfg.method != "potential-optimal"
        critic = CriticParams.from_config(cfg).kernel_params(n, learn and model != kernel.GENERIC)
        external = external or model == kernel.GENERIC
        self.P = kernel.params(
            model=model,
            has_heading=robot.heading,
            R=cfg.detection_radius,
            r=cfg.safety_distance,
            heading_fixed=cfg.heading_mode == "fixed",
            learn=learn,
            dt=substeps * cfg.timestep,
            timestep=cfg.timestep,
            goal_radius=cfg.goal_radius,
            vmax=cfg.vmax,
            wmax=cfg.turn_rate_max,
            reach_tol=cfg.reach_tolerance,
            removes=robot.removes_at_goal,  # Section IV-B: arriving robots leave the scene
            stop_on_violation=cfg.stop_on_violation,
            substeps=substeps,
            log_every=log_every,
            n_ctrl=n_ctrl,
            external=external,
            drive_unicycle=sim.robot.drive == "unicycle",
            end_when_reached=cfg.end_when_reached,
            obstacles=obstacles,
            saturate=cfg.saturation_aware,
            rotation_gain=cfg.rotation_gain,
            state_weight=cfg.state_weight,
            repulsion_radius=cfg.repulsion_radius,
            guard=guard.params if guard is not None and not external else None,  # external: Python filters
            **critic,
        )
        if cfg.method == "potential-optimal":
            W = QuadraticBasis(n).identity_weights()[None, :].repeat(N, 0)  # W^T phi(z~) = ||z~||^2, fixed
        else:
            W = np.array(ep.W0, dtype=float)
            if cfg.weight_init_optimal:  # sqrt(q) ||z~||^2, the unconstrained optimum for Q = q I (integrator)
                a, b = np.triu_indices(n)
                W += np.sqrt(cfg.state_weight) * (a == b).astype(float)[None, :]
        self.C = kernel.counters(sim.time())
        self.ist, self.fst = self.C
        # logs preallocated at their final size (trimmed at the end); weights, controls and errors in float32
        # (figures only: 7 significant digits), positions and times in float64 (audits and videos re-read them)
        S = log_samples(n_ctrl, log_every)
        self.L = kernel.Logs(
            time=np.zeros(S),
            positions=np.zeros((S, N, 2)),
            headings=np.zeros((S, N) if n == 4 else (S, 0)),
            weights=np.zeros((S, N, eta), np.float32),
            controls=np.zeros((S, N, 2), np.float32),
            min_distance=np.zeros(S),
            max_error=np.zeros(S),
            errors=np.zeros((S, N), np.float32),
            active=np.zeros((S, N), bool),
        )
        self.logs = self.L._asdict()
        gh = ep.goal_headings if ep.goal_headings is not None else np.zeros(N)
        self.st = kernel.robot_state(goals=ep.goals, W=W, goal_th=gh)
        st = self.st
        self.active, self.arrival, self.u, self.p, self.th, self.W = st.active, st.arrival, st.u, st.p, st.th, st.W
        self.M = kernel.MjViews(**sim.kernel_arrays())
        self.mj_step = _mj_step()
        # critic_step's scratch, for the external mode only: the kernel's own loop makes its own, and a first call
        # of workspace from Python loads one more compiled function from numba's cache (~25 ms a process)
        self.ws = kernel.workspace(N) if self.P.external else None

    def run(self, k_end: int) -> int:
        return kernel.run(k_end, self.mj_step, self.P, self.M, self.st, self.C, self.L)

    def ensure_compiled(self) -> float:
        """Compile (or load from numba's cache) the kernel functions this episode calls, now."""
        from ..core.compiled import ensure_compiled

        key = (type(self.P), self.P.has_heading, self.P.external)
        if key in _ENSURED:  # the argument types depend on these only: typing them again costs ~50 ms
            return 0.0
        _ENSURED.add(key)
        calls = kernel.compile_calls(self.k, self.mj_step, self.P, self.M, self.st, self.C, self.L)
        if self.P.external:
            calls += [
                (kernel.critic_step, (self.P, self.st, self.C, self.ws)),
                (kernel.read_and_arrive, (self.P, self.M, self.st, self.C)),
            ]
        return ensure_compiled(calls)

    def critic_step(self) -> int:
        """Algorithm 1 for every robot, once: the kernel's own step, or for a generic robot type (22)/(23) and
        (21) on its registered f, g (core.generic) with the kernel's neighbours and potential (10)."""
        if self.P.model != kernel.GENERIC:
            return kernel.critic_step(self.P, self.st, self.C, self.ws)
        P, st, dyn = self.P, self.st, self.robot.dynamics
        self.ws, cnt = kernel.pairs_within(st.p, st.active, P.R, len(st.p) <= kernel.DENSE_MAX, self.ws)
        _, pi, pj, pd = self.ws
        k = kernel.potential_gradient(st.p, st.active, pi, pj, pd, cnt, P.R_rep, P.r, st.V, st.gV)  # (10)
        if k >= 0:
            self.ist[kernel.FIRST_I], self.ist[kernel.FIRST_J], self.fst[kernel.BAD_D] = pi[k], pj[k], pd[k]
            return kernel.UNDEFINED
        z, zt = generic.errors(dyn, st.p, st.th if P.has_heading else None, st.goals, st.goal_th, P.heading_fixed)
        u = generic.critic_step(
            self.basis,
            dyn,
            z,
            zt,
            st.W,
            st.gV,
            st.active,
            alpha=P.alpha,
            F=P.F,
            stabiliser=P.stabiliser,
            margin=P.margin,
            switch_applied=P.switch_applied,
            learn=P.learn,
            dt=P.dt,
        )
        st.u[:] = generic.servo_targets(dyn, z, u, self.robot.drive) * st.active[:, None]
        return kernel.RUNNING

    def arrivals(self) -> bool:
        """Read the state and let unicycles inside their goal region leave the scene (the kernel's own
        step, run from Python); False if the state is not finite."""
        return kernel.read_and_arrive(self.P, self.M, self.st, self.C)

    @property
    def k(self) -> int:
        return int(self.ist[kernel.K])

    def time(self) -> float:
        return float(self.fst[kernel.TIME])


@dataclass
class Built:
    """One episode ready to step: the scenario draw, the MuJoCo world, the guard and method (or None), the
    kernel's arrays (``run``) and the loop sizes. Built by :func:`build_episode`; the episode loop and
    :mod:`mj_saferl.envs` step it."""

    cfg: Config
    robot: object
    dyn: object
    ep: object
    sim: object
    guard: SafetyGuard | None
    method: object
    run: _Run
    n_ctrl: int
    substeps: int
    dt: float
    roadmap: object = None  # core.roadmap.Roadmap with waypoints = "roadmap" among obstacles (else None)


def build_episode(cfg: Config, external: bool | None = None, guard: bool | None = None, reuse: bool = False) -> Built:
    """Scenario, scene, guard, method and kernel arrays of one episode of ``cfg``.

    external: Python gives the commands once per control step (default: with a Python method or the roadmap; the
    guard alone runs inside kernel.run); guard: build the safety guard (default ``cfg.guard``); reuse: the Sim's
    (see run_episode)."""
    from ..sim import Sim  # MuJoCo is imported only when an episode runs
    from ..viz.render import robot_colors

    robot = get_robot(cfg.dynamics)
    dyn = robot.dynamics
    ep = make_episode(cfg, robot.basis_size)
    obstacles = obstacle_pack(cfg, ep.obstacles)
    N, R, r = cfg.robots, cfg.detection_radius, cfg.safety_distance
    extent = 1.25 * max(float(np.max(np.abs(ep.starts))), float(np.max(np.abs(ep.goals)))) + R
    if ep.obstacles:  # the floor covers the obstacles too
        extent = max(extent, *(float(np.max(np.abs(v))) + R for v in obstacle_polygons(ep.obstacles)))
    limits = robot.ctrl_limits(cfg.vmax, cfg.turn_rate_max)
    sim = Sim(
        robot,
        N,
        hull_radius=r / 2,
        timestep=cfg.timestep,
        half_extent=extent,
        robot_file=Path(cfg.robot_file) if cfg.robot_file else None,
        ctrl_limits=limits,
        starts=ep.starts,
        goals=ep.goals,
        colors=robot_colors(N),
        obstacles=ep.obstacles,
        reuse=reuse,
    )
    sim.set_pose(ep.starts, ep.headings)
    substeps = int(round(cfg.control_period / cfg.timestep))
    dt = substeps * cfg.timestep
    sg = None
    if cfg.guard if guard is None else guard:  # (Config.method "critic+guard" implies it)
        reason = check_step_size(
            r,
            R,
            dt,
            sim.servo_lag(),
            cfg.vmax,
            cfg.guard_margin,
            cfg.timestep,
            cfg.turn_rate_max if robot.guard == "unicycle" else None,
        )
        if reason:  # the loaded model's own servo lag (a custom robot_file may differ from the shipped one)
            raise ConfigError(f"guard: this configuration cannot be made safe: {reason}")
        sg = SafetyGuard(
            r,
            R,
            dt,
            sim.servo_lag(),
            cfg.vmax,
            margin=cfg.guard_margin,
            gamma=cfg.guard_gamma,
            dynamics=robot.guard,
            turn_rate_max=cfg.turn_rate_max,
            timestep=cfg.timestep,
            obstacles=obstacles,
        )
    method = None
    if cfg.method not in KERNEL_METHODS:
        method = make_method(
            cfg.method,
            MethodSetup(
                cfg, cfg.dynamics, ep.goals, ep.goal_headings, R, r, dt, cfg.vmax, cfg.turn_rate_max, ep.obstacles
            ),
        )
    n_ctrl = int(round(cfg.duration / dt))
    log_every = max(1, int(round(cfg.log_interval / dt)))
    roadmap = episode_roadmap(cfg, ep, obstacles, method)
    if external is None:  # Python controls once per control step (the roadmap steers at the control rate)
        external = method is not None or roadmap is not None
    run = _Run(cfg, sim, ep, robot, substeps, n_ctrl, log_every, external=external, obstacles=obstacles, guard=sg)
    return Built(cfg, robot, dyn, ep, sim, sg, method, run, n_ctrl, substeps, dt, roadmap)


def episode_roadmap(cfg: Config, ep, obstacles, method):
    """The episode's waypoint roadmap (:mod:`mj_saferl.core.roadmap`) with waypoints = "roadmap" among
    obstacles, else None. A Python method is steered through its ``goals`` array, so it must have one."""
    if cfg.waypoints != "roadmap" or not ep.obstacles:
        return None
    if method is not None and not isinstance(getattr(method, "goals", None), np.ndarray):
        raise ConfigError(
            f"waypoints: got 'roadmap' with method {cfg.method!r}, which has no goals array to "
            "steer; expected waypoints = 'none' for it"
        )
    from ..core.roadmap import Roadmap

    return Roadmap(
        ep.obstacles,
        obstacles.safe,
        ep.goals,
        cfg.waypoint_clearance,
        node_distance=obstacles.sense,
        keep_right=cfg.waypoint_passing_side,
    )


def steer(b: Built, waypoints: np.ndarray):
    """Point the controller of this control step at the roadmap's waypoints (N, 2): the method's goals, or
    the critic's z_g (its error z~ is to the waypoint). Returns the function that restores the final goals
    (arrival, removal, logs and success count the final goals only)."""
    b.roadmap.waypoints(b.run.p, b.run.active, waypoints)
    if b.method is not None:
        b.method.goals = waypoints
        return lambda: None
    goals = b.run.st.goals
    final = b.roadmap.goals
    goals[:] = waypoints

    def restore():
        goals[:] = final

    return restore


def episode_log(run: _Run, has_heading: bool) -> dict:
    """The log rows written so far (views into the preallocated buffers)."""
    n_log = int(run.ist[kernel.NLOG])
    log = {k: v[:n_log] for k, v in run.logs.items()}
    if not has_heading:
        del log["headings"]
    return log


def episode_summary(b: Built, log: dict, stopped, wall: float, startup: float) -> dict:
    """summary.json's fields for the episode so far (the audit, MuJoCo's contacts, arrivals, guard, method).

    stopped: what ended it early -- None / False (nothing), True or a SafetyViolation, a NonFiniteError or a
    PotentialUndefined (see STATUSES)."""
    cfg, run, sim, ep = b.cfg, b.run, b.sim, b.ep
    N = cfg.robots
    audit = _audit_summary(run)
    arrival = run.arrival
    removes = bool(run.P.removes)
    steps, contacts = int(run.ist[kernel.STEPS]), int(run.ist[kernel.CONTACTS])
    p_final = sim.positions()
    final_dist = np.linalg.norm(p_final - ep.goals, axis=1)
    if removes:
        reached = int(np.count_nonzero(~np.isnan(arrival)))
    else:
        reached = int(np.count_nonzero(final_dist <= cfg.reach_tolerance))
    return {
        "dynamics": cfg.dynamics,
        "robots": N,
        "seed": cfg.seed,
        "preset": cfg.preset,
        "scenario": cfg.scenario,
        "scenario_version": cfg.scenario_version,
        "sim_seconds": sim.time(),
        "steps": steps,
        "control_steps": run.k,
        "safety_distance": cfg.safety_distance,
        "detection_radius": cfg.detection_radius,
        **audit,
        "robot_contacts": contacts - audit["obstacle_contacts"],  # robot-robot (obstacles counted apart)
        # false once a violation or contact was seen; null (unknown) for a run stopped by a non-finite state
        "collision_free": False
        if contacts or audit["violations"]
        else (None if isinstance(stopped, NonFiniteError) else True),
        "status": _status(stopped),
        "reached": reached,
        "reach_rule": (
            f"entered the goal region of radius {cfg.goal_radius:g} m"
            if removes
            else f"within {cfg.reach_tolerance:g} m of the goal at the end"
        ),
        "all_reached": reached == N,
        "arrival_times": [None if np.isnan(a) else float(a) for a in arrival] if removes else None,
        # the last iteration always logs
        "final_max_error": _finite_or_none(log["max_error"][-1]) if len(log["max_error"]) else None,
        "final_max_goal_distance": float(np.max(final_dist)),
        "wall_seconds": wall,
        "startup_seconds": startup,
        "mujoco_warnings": sim.warnings(),
        "speed_limit": cfg.vmax,
        "guard": b.guard.summary() if b.guard is not None else None,
        "method": cfg.method,
        "method_options": cfg.method_options,  # the method's own options, defaults filled ([method] table)
        "method_info": b.method.summary() if hasattr(b.method, "summary") else None,
        "waypoints": b.roadmap.summary() if b.roadmap is not None else None,
    }


def _simulate(cfg: Config, progress, t_start: float, live=None, reuse: bool = False):
    """The loop. Returns (EpisodeResult, Sim, the SafetyViolation that stopped it or None)."""
    b = build_episode(cfg, reuse=reuse)
    robot, dyn, sim, guard, method, run, n_ctrl = b.robot, b.dyn, b.sim, b.guard, b.method, b.run, b.n_ctrl
    r = cfg.safety_distance
    run.ensure_compiled()  # before the clock: a first compile says so and counts as startup, not loop time
    startup = time.perf_counter() - t_start
    bar = _progress_bar(progress, n_ctrl, cfg)
    t_loop = time.perf_counter()
    frame = max(1, round(1 / (30 * b.dt)))  # control steps per live frame
    waypoints = b.ep.goals.copy() if b.roadmap is not None else None
    status = kernel.RUNNING
    failure = None  # a NonFiniteError / PotentialUndefined: the run is recorded up to it, then it is raised
    try:
        while status == kernel.RUNNING:
            if run.P.external:
                # one control step: the controller in Python (a baseline, or the critic with the guard after it)
                if not run.arrivals():
                    status = kernel.NONFINITE
                    break
                if run.k < n_ctrl and run.active.any() and not run.ist[kernel.STOPPED]:
                    restore = steer(b, waypoints) if waypoints is not None else None
                    if method is None:
                        undefined = run.critic_step() == kernel.UNDEFINED
                        if restore is not None:
                            restore()
                        if undefined:
                            status = kernel.UNDEFINED
                            break
                    else:
                        run.u[:] = method.control(
                            run.time(),
                            run.p.copy(),
                            run.th.copy() if sim.has_heading else None,
                            sim.velocities(),
                            run.active.copy(),
                        )
                        run.u[~run.active] = 0.0
                        if run.P.model == kernel.GENERIC:  # the robot type's own map from u to its servos
                            z = dyn.state(run.p, run.th if sim.has_heading else None)
                            run.u[:] = generic.servo_targets(dyn, z, run.u, robot.drive) * run.active[:, None]
                    check_finite("control", run.u, run.time())
                    check_finite("weights", run.W, run.time())
                    if guard is not None:  # beyond the paper: keep pairs apart between samples
                        run.u[:], _ = guard.filter(
                            run.p,
                            run.u,
                            run.active,
                            velocities=sim.velocities(),
                            headings=run.th if sim.has_heading else None,
                        )
                status = run.run(run.k + 1)
            else:
                status = run.run(run.k + (2000 if live is None else frame))
            bad = sim.diverged()
            if bad:
                raise NonFiniteError(
                    f"MuJoCo reported an unstable simulation ({bad}) by t = {sim.time():.6g} s: "
                    "the commands were too large for the timestep "
                    f"(max |u| = {np.max(np.abs(run.u)):.4g})"
                )
            if bar is not None:
                bar.update(min(run.k, n_ctrl) - bar.n)
            if live is not None and (not run.P.external or run.k % frame == 0) and live(sim, run.time()) is False:
                live = None  # the viewer was closed: the episode goes on
        if status == kernel.NONFINITE:
            _raise_nonfinite(run, dyn, sim)
        if status == kernel.UNDEFINED:
            raise undefined_error(run.ist, run.fst, r)
    except (NonFiniteError, PotentialUndefined) as exc:
        failure = exc
    stopped = failure
    audit = _audit_summary(run)
    if failure is None and status == kernel.VIOLATION:
        fv = audit["first_violation"]
        stopped = SafetyViolation(fv["time"], fv["pair"], fv["distance"], fv["kind"], fv.get("safety_distance", r))
    wall = time.perf_counter() - t_loop
    if bar is not None:
        bar.close()
    log = episode_log(run, sim.has_heading)  # views: no second copy of a large log
    summary = episode_summary(b, log, stopped, wall, startup)
    return EpisodeResult(cfg, summary, log), sim, stopped


def _audit_summary(run: _Run) -> dict:
    ist, fst = run.ist, run.fst
    first = None
    if ist[kernel.FIRST_I] >= 0:
        first = {
            "time": float(fst[kernel.FIRST_T]),
            "pair": [int(ist[kernel.FIRST_I]), int(ist[kernel.FIRST_J])],
            "distance": float(fst[kernel.FIRST_D]),
            "kind": "centre" if ist[kernel.FIRST_KIND] == 0 else "swept",
        }
    O = run.P.obstacles
    if ist[kernel.OBS_FIRST_I] >= 0 and (first is None or fst[kernel.OBS_FIRST_T] < first["time"]):
        k = int(ist[kernel.OBS_FIRST_K])
        first = {
            "time": float(fst[kernel.OBS_FIRST_T]),
            "pair": [int(ist[kernel.OBS_FIRST_I]), k],
            "distance": float(fst[kernel.OBS_FIRST_D]),
            "kind": "obstacle",
            "how": "centre" if ist[kernel.OBS_FIRST_KIND] == 0 else "swept",
            "safety_distance": float(O.safe[k]),
        }
    # no pair ever (robots = 1, or all but one left): null, not Infinity (strict JSON)
    return {
        "min_distance": _finite_or_none(fst[kernel.MIN_DIST]),
        "min_swept_distance": _finite_or_none(fst[kernel.MIN_SWEPT]),
        "violations": int(ist[kernel.NVIOL] + ist[kernel.OBS_NVIOL]),
        "violating_steps": int(ist[kernel.NVSTEPS] + ist[kernel.OBS_NVSTEPS]),
        "first_violation": first,
        # static obstacles (robot centre to surface): counted apart, and in the totals above
        "obstacles": len(O.kind),
        "obstacle_violations": int(ist[kernel.OBS_NVIOL]),
        "min_obstacle_distance": _finite_or_none(fst[kernel.OBS_MIN_DIST]),
        "min_obstacle_swept_distance": _finite_or_none(fst[kernel.OBS_MIN_SWEPT]),
        "obstacle_contacts": int(ist[kernel.OBS_CONTACTS]),
    }


def obstacle_pack(cfg: Config, obstacles):
    """The kernel's obstacle arrays and grid for this config (r_o default: obstacle_safety_distance or r; the
    range R_o of the critic's obstacle term: obstacle_detection_radius or R)."""
    from ..core.obstacles import pack
    from ..scenarios import obstacle_detection_radius, obstacle_safety_distance

    return pack(tuple(obstacles), obstacle_safety_distance(cfg), cfg.detection_radius, obstacle_detection_radius(cfg))


def obstacle_polygons(obstacles):
    from ..core.obstacles import polygon

    return [np.asarray(polygon(o)) for o in obstacles]


STATUSES = {
    "completed": "ran to its end (duration, or every robot at its goal)",
    "safety_violation": "stopped at the first safety violation (stop_on_violation)",
    "non_finite": "stopped: a state, control or weight became non-finite, or MuJoCo diverged",
    "potential_undefined": "stopped: a pair came within r, where the potential (10) is undefined",
}


def _status(stopped) -> str:
    if stopped is None or stopped is False:
        return "completed"
    if stopped is True or isinstance(stopped, SafetyViolation):
        return "safety_violation"
    if isinstance(stopped, PotentialUndefined):
        return "potential_undefined"
    return "non_finite"


def _finite_or_none(x) -> float | None:
    x = float(x)
    return x if np.isfinite(x) else None


def _raise_nonfinite(run: _Run, dyn, sim) -> None:
    """The kernel found a non-finite state, control or weight: raise NonFiniteError naming the robot."""
    what = int(run.ist[kernel.BAD_WHAT])
    t = run.time()
    if what == kernel.BAD_STATE:
        check_finite("state", dyn.state(sim.positions(), sim.headings()), t)
    check_finite("control", run.u, t)
    check_finite("weights", run.W, t)
    raise NonFiniteError(f"a non-finite value appeared at t = {t:.6g} s")  # not reached: one of the above raises


def _write(result: EpisodeResult, sim, d: Path) -> None:
    """summary.json, config.toml, model.xml and log.npz into directory d."""
    sim.save_xml(d / "model.xml")
    (d / "config.toml").write_text(to_toml(result.config))
    np.savez_compressed(d / "log.npz", **result.log)
    (d / "summary.json").write_text(dumps(result.summary))  # strict JSON: null, never NaN / Infinity


def _progress_bar(progress, total: int, cfg: Config):
    if progress is None:
        progress = sys.stderr.isatty() and total > 5000
    if not progress:
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc=f"{cfg.dynamics} x{cfg.robots} seed {cfg.seed}", unit="ctrl", leave=False)
