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
from ..core.dynamics import get_dynamics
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


def run_episode(config: Config, out: str | Path | None = None, overwrite: bool = False,
                progress: bool | None = None) -> EpisodeResult:
    """Run one episode of ``config``; if ``out`` is given, write the run directory there.

    The directory is filled under a temporary name and renamed when complete, so it is either
    complete or absent. Every physics step is audited (centre and swept distance of every pair);
    with ``config.stop_on_violation`` the first violation ends the episode, the run directory is
    written with ``status = "safety_violation"`` and :class:`SafetyViolation` is raised (its
    ``result`` attribute holds the recorded run). Non-finite state, control or weights raise
    :class:`NonFiniteError` naming the robot, a pair within r at a control step (with
    ``stop_on_violation = false``) raises :class:`PotentialUndefined`; both carry ``result`` too, and the
    run directory is written with ``status`` "non_finite" / "potential_undefined" (see :data:`STATUSES`). progress: show a progress bar (default: when stderr
    is a terminal and the run is long).
    """
    t_start = time.perf_counter()
    tmp = _prepare_out(Path(out), overwrite) if out is not None else None
    try:
        result, sim, stopped = _simulate(config, progress, t_start)
        if tmp is not None:
            _write(result, sim, tmp)
            _finish_out(tmp, Path(out), overwrite)
            result.out = Path(out)
        if stopped is not None:
            stopped.result = result   # the recorded run up to the stop (written with its status, see STATUSES)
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


class _Run:
    """The arrays of one episode that mj_saferl.kernel.run reads and writes (see its docstring)."""

    def __init__(self, cfg: Config, sim, ep, eta: int, n: int, substeps: int, n_ctrl: int, log_every: int,
                 external: bool):
        N = cfg.robots
        prm, fl = kernel.pack(n, cfg.detection_radius, cfg.safety_distance, cfg.alpha, cfg.F, cfg.stabiliser,
                              cfg.stabiliser_margin, cfg.stabiliser_switch == "applied", cfg.heading_mode == "fixed",
                              cfg.method != "potential-optimal", substeps * cfg.timestep, cfg.timestep,
                              cfg.goal_radius, cfg.vmax,
                              removes=cfg.dynamics == "unicycle",   # Section IV-B: arriving robots leave the scene
                              stop_on_violation=cfg.stop_on_violation, substeps=substeps, log_every=log_every,
                              n_ctrl=n_ctrl, external=external, drive_unicycle=sim.robot.drive == "unicycle",
                              end_when_reached=cfg.end_when_reached, reach_tolerance=cfg.reach_tolerance,
                              turn_rate_max=cfg.turn_rate_max)
        if cfg.method == "potential-optimal":
            a, b = np.triu_indices(n)
            W = (a == b).astype(float)[None, :].repeat(N, 0)   # W*^T phi(z~) = ||z~||^2, fixed
        else:
            W = np.array(ep.W0, dtype=float)
        ist, fst = kernel.state(sim.time())
        # logs preallocated at their final size (trimmed at the end); weights, controls and errors in float32
        # (figures only: 7 significant digits), positions and times in float64 (audits and videos re-read them)
        S = log_samples(n_ctrl, log_every)
        self.logs = {"time": np.zeros(S), "positions": np.zeros((S, N, 2)),
                     "headings": np.zeros((S, N) if n == 4 else (S, 0)),
                     "weights": np.zeros((S, N, eta), np.float32), "controls": np.zeros((S, N, 2), np.float32),
                     "min_distance": np.zeros(S), "max_error": np.zeros(S), "errors": np.zeros((S, N), np.float32),
                     "active": np.zeros((S, N), bool)}
        gh = ep.goal_headings if ep.goal_headings is not None else np.zeros(N)
        self.active = np.ones(N, dtype=bool)
        self.arrival = np.full(N, np.nan)
        self.u = np.zeros((N, 2))
        self.p, self.th, self.p_prev = np.zeros((N, 2)), np.zeros(N), np.zeros((N, 2))
        self.W, self.ist, self.fst, self.fl, self.prm = W, ist, fst, fl, prm
        self.goals = np.ascontiguousarray(ep.goals, dtype=float)
        self.goal_th = np.asarray(gh, dtype=float)
        self.gV, self.V = np.zeros((N, 2)), np.zeros(N)
        ka = self.ka = sim.kernel_arrays()
        L = self.logs
        self.args = (kernel.mj_step_function(), ka["m_addr"], ka["d_addr"], ka["qpos"], ka["ctrl"], ka["sensordata"],
                     ka["contact_adr"], ka["warnings"], ka["bad_warnings"], ka["qx"], ka["qy"], ka["qth"], ka["act"],
                     ka["hull_geom"], ka["geom_contype"], ka["geom_conaffinity"], self.goals, self.goal_th, W,
                     self.active, self.arrival, self.u, self.p, self.th, self.p_prev, prm, fl, ist, fst, self.gV,
                     self.V, L["time"], L["positions"],
                     L["headings"], L["weights"], L["controls"], L["min_distance"], L["max_error"], L["errors"],
                     L["active"])
        self.critic_args = (self.p, self.th, self.active, self.goals, self.goal_th, W, self.u, prm, fl,
                            self.gV, self.V, ist, fst, kernel.workspace(N))

    def run(self, k_end: int) -> int:
        return kernel.run(k_end, *self.args)

    def arrivals(self) -> bool:
        """Read the state and let unicycles inside their goal region leave the scene (the kernel's own
        step, run from Python); False if the state is not finite."""
        ka = self.ka
        return kernel.read_and_arrive(ka["qpos"], ka["qx"], ka["qy"], ka["qth"], ka["ctrl"], ka["act"], ka["hull_geom"],
                                      ka["geom_contype"], ka["geom_conaffinity"], self.goals, self.active, self.arrival,
                                      self.u, self.p, self.th, self.fl, self.prm, self.fst)

    @property
    def k(self) -> int:
        return int(self.ist[kernel.K])

    def time(self) -> float:
        return float(self.fst[kernel.TIME])


def _simulate(cfg: Config, progress, t_start: float):
    """The loop. Returns (EpisodeResult, Sim, the SafetyViolation that stopped it or None)."""
    from ..sim import ROBOT_MODELS, Sim   # MuJoCo is imported only when an episode runs

    dyn = get_dynamics(cfg.dynamics)
    basis = QuadraticBasis(dyn.n)
    ep = make_episode(cfg, basis.eta)
    N, R, r = cfg.robots, cfg.detection_radius, cfg.safety_distance
    extent = 1.25 * max(float(np.max(np.abs(ep.starts))), float(np.max(np.abs(ep.goals)))) + R
    limits = (cfg.vmax, cfg.vmax, cfg.turn_rate_max) if cfg.dynamics == "unicycle" else (cfg.vmax, cfg.vmax)
    sim = Sim(ROBOT_MODELS[cfg.dynamics], N, hull_radius=r / 2, timestep=cfg.timestep, half_extent=extent,
              robot_file=Path(cfg.robot_file) if cfg.robot_file else None, ctrl_limits=limits)
    sim.set_pose(ep.starts, ep.headings)
    substeps = int(round(cfg.control_period / cfg.timestep))
    dt = substeps * cfg.timestep
    guard = None
    if cfg.guard:   # (Config.method "critic+guard" implies it)
        reason = check_step_size(r, R, dt, sim.servo_lag(), cfg.vmax, cfg.guard_margin, cfg.timestep,
                                 cfg.turn_rate_max if cfg.dynamics == "unicycle" else None)
        if reason:  # the loaded model's own servo lag (a custom robot_file may differ from the shipped one)
            raise ConfigError(f"guard: this configuration cannot be made safe: {reason}")
        guard = SafetyGuard(r, R, dt, sim.servo_lag(), cfg.vmax, margin=cfg.guard_margin, gamma=cfg.guard_gamma,
                            dynamics=cfg.dynamics, turn_rate_max=cfg.turn_rate_max, timestep=cfg.timestep)
    method = None
    if cfg.method not in KERNEL_METHODS:
        method = make_method(cfg.method, MethodSetup(cfg, cfg.dynamics, ep.goals, ep.goal_headings, R, r, dt,
                                                     cfg.vmax, cfg.turn_rate_max))
    n_ctrl = int(round(cfg.duration / dt))
    log_every = max(1, int(round(cfg.log_interval / dt)))
    run = _Run(cfg, sim, ep, basis.eta, dyn.n, substeps, n_ctrl, log_every,
               external=guard is not None or method is not None)   # Python controls once per control step
    startup = time.perf_counter() - t_start
    bar = _progress_bar(progress, n_ctrl, cfg)
    t_loop = time.perf_counter()
    status = kernel.RUNNING
    failure = None   # a NonFiniteError / PotentialUndefined: the run is recorded up to it, then it is raised
    try:
        while status == kernel.RUNNING:
            if run.fl[kernel.EXTERNAL]:
                # one control step: the controller in Python (a baseline, or the critic with the guard after it)
                if not run.arrivals():
                    status = kernel.NONFINITE
                    break
                if run.k < n_ctrl and run.active.any() and not run.ist[kernel.STOPPED]:
                    if method is None:
                        if kernel.critic_step(*run.critic_args) == kernel.UNDEFINED:
                            status = kernel.UNDEFINED
                            break
                    else:
                        run.u[:] = method.control(run.time(), run.p.copy(), run.th.copy() if sim.has_heading else None,
                                                  sim.velocities(), run.active.copy())
                        run.u[~run.active] = 0.0
                    check_finite("control", run.u, run.time())
                    check_finite("weights", run.W, run.time())
                    if guard is not None:   # beyond the paper: keep pairs apart between samples
                        run.u[:], _ = guard.filter(run.p, run.u, run.active, velocities=sim.velocities(),
                                                   headings=run.th if sim.has_heading else None)
                status = run.run(run.k + 1)
            else:
                status = run.run(run.k + 2000)
            bad = sim.diverged()
            if bad:
                raise NonFiniteError(f"MuJoCo reported an unstable simulation ({bad}) by t = {sim.time():.6g} s: "
                                     f"the commands were too large for the timestep (max |u| = {np.max(np.abs(run.u)):.4g})")
            if bar is not None:
                bar.update(min(run.k, n_ctrl) - bar.n)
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
        stopped = SafetyViolation(fv["time"], fv["pair"], fv["distance"], fv["kind"], r)
    k = run.k
    logs, n_log = run.logs, int(run.ist[kernel.NLOG])
    active, arrival = run.active, run.arrival
    removes = bool(run.fl[kernel.REMOVES])
    steps, contacts = int(run.ist[kernel.STEPS]), int(run.ist[kernel.CONTACTS])
    wall = time.perf_counter() - t_loop
    if bar is not None:
        bar.close()
    log = {k: v[:n_log] for k, v in logs.items()}   # views: no second copy of a large log
    del logs
    if not sim.has_heading:
        del log["headings"]
    p_final = sim.positions()
    final_dist = np.linalg.norm(p_final - ep.goals, axis=1)
    if removes:
        reached = int(np.count_nonzero(~np.isnan(arrival)))
    else:
        reached = int(np.count_nonzero(final_dist <= cfg.reach_tolerance))
    warnings = sim.warnings()
    summary = {
        "dynamics": cfg.dynamics,
        "robots": N,
        "seed": cfg.seed,
        "preset": cfg.preset,
        "sim_seconds": sim.time(),
        "steps": steps,
        "control_steps": k,
        "safety_distance": r,
        "detection_radius": R,
        **audit,
        "robot_contacts": contacts,
        # false once a violation or contact was seen; null (unknown) for a run stopped by a non-finite state
        "collision_free": False if contacts or audit["violations"] else (
            None if isinstance(failure, NonFiniteError) else True),
        "status": _status(stopped),
        "reached": reached,
        "reach_rule": (f"entered the goal region of radius {cfg.goal_radius:g} m" if removes
                       else f"within {cfg.reach_tolerance:g} m of the goal at the end"),
        "all_reached": reached == N,
        "arrival_times": [None if np.isnan(a) else float(a) for a in arrival] if removes else None,
        "final_max_error": _finite_or_none(log["max_error"][-1]) if n_log else None,   # the last iteration logs
        "final_max_goal_distance": float(np.max(final_dist)),
        "wall_seconds": wall,
        "startup_seconds": startup,
        "mujoco_warnings": warnings,
        "speed_limit": cfg.vmax,
        "guard": guard.summary() if guard is not None else None,
        "method": cfg.method,
        "method_info": method.summary() if hasattr(method, "summary") else None,
    }
    return EpisodeResult(cfg, summary, log), sim, stopped


def _audit_summary(run: _Run) -> dict:
    ist, fst = run.ist, run.fst
    first = None
    if ist[kernel.FIRST_I] >= 0:
        first = {"time": float(fst[kernel.FIRST_T]), "pair": [int(ist[kernel.FIRST_I]), int(ist[kernel.FIRST_J])],
                 "distance": float(fst[kernel.FIRST_D]), "kind": "centre" if ist[kernel.FIRST_KIND] == 0 else "swept"}
    # no pair ever (robots = 1, or all but one left): null, not Infinity (strict JSON)
    return {"min_distance": _finite_or_none(fst[kernel.MIN_DIST]),
            "min_swept_distance": _finite_or_none(fst[kernel.MIN_SWEPT]),
            "violations": int(ist[kernel.NVIOL]), "violating_steps": int(ist[kernel.NVSTEPS]), "first_violation": first}


STATUSES = {"completed": "ran to its end (duration, or every robot at its goal)",
            "safety_violation": "stopped at the first safety violation (stop_on_violation)",
            "non_finite": "stopped: a state, control or weight became non-finite, or MuJoCo diverged",
            "potential_undefined": "stopped: a pair came within r, where the potential (10) is undefined"}


def _status(stopped) -> str:
    if stopped is None:
        return "completed"
    if isinstance(stopped, SafetyViolation):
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
    raise NonFiniteError(f"a non-finite value appeared at t = {t:.6g} s")   # not reached: one of the above raises


def _write(result: EpisodeResult, sim, d: Path) -> None:
    """summary.json, config.toml, model.xml and log.npz into directory d."""
    sim.save_xml(d / "model.xml")
    (d / "config.toml").write_text(to_toml(result.config))
    np.savez_compressed(d / "log.npz", **result.log)
    (d / "summary.json").write_text(dumps(result.summary))   # strict JSON: null, never NaN / Infinity


def _progress_bar(progress, total: int, cfg: Config):
    if progress is None:
        progress = sys.stderr.isatty() and total > 5000
    if not progress:
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc=f"{cfg.dynamics} x{cfg.robots} seed {cfg.seed}", unit="ctrl", leave=False)
