"""The episode loop: scenario + MuJoCo + Algorithm 1 -> recorded trajectory, summary and run directory."""
from __future__ import annotations

import json
import os
import shutil
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .critic import CriticParams
from .controller import SafeCriticController
from .dynamics import get_dynamics
from .basis import QuadraticBasis
from .audit import Auditor, NonFiniteError, SafetyViolation, check_finite
from .guard import SafetyGuard, check_step_size
from .metrics import error_norms, min_pair_distance
from .scenario import Config, ConfigError, make_episode, to_toml


@dataclass
class EpisodeResult:
    """summary: the summary.json dict; log: the log.npz arrays; out: the run directory (or None)."""

    config: Config
    summary: dict
    log: dict
    out: Path | None = None


def _prepare_out(out: Path, overwrite: bool) -> Path:
    """Check the output directory before anything runs; return the temporary directory to fill."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"out: {out} exists and is not a directory, expected a new or empty directory")
    if out.is_dir() and any(out.iterdir()) and not overwrite:
        raise ConfigError(f"out: {out} exists and is not empty, expected a new or empty directory (or --overwrite)")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.parent / f".{out.name}.incomplete-{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir()
    return tmp


def _finish_out(tmp: Path, out: Path) -> None:
    if out.exists():
        shutil.rmtree(out)
    os.replace(tmp, out)


def run_episode(config: Config, out: str | Path | None = None, overwrite: bool = False,
                progress: bool | None = None) -> EpisodeResult:
    """Run one episode of ``config``; if ``out`` is given, write the run directory there.

    The directory is filled under a temporary name and renamed when complete, so it is either
    complete or absent. Every physics step is audited (centre and swept distance of every pair);
    with ``config.stop_on_violation`` the first violation ends the episode, the run directory is
    written with ``status = "safety_violation"`` and :class:`SafetyViolation` is raised (its
    ``result`` attribute holds the recorded run). Non-finite state, control or weights raise
    :class:`NonFiniteError` naming the robot. progress: show a progress bar (default: when stderr
    is a terminal and the run is long).
    """
    t_start = time.perf_counter()
    tmp = _prepare_out(Path(out), overwrite) if out is not None else None
    try:
        result, sim, stopped = _simulate(config, progress, t_start)
        if tmp is not None:
            _write(result, sim, tmp)
            _finish_out(tmp, Path(out))
            result.out = Path(out)
        if stopped is not None:
            stopped.result = result   # the recorded run up to the violation (written with status "safety_violation")
            raise stopped
        return result
    except BaseException:
        if tmp is not None and tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
        raise


def _simulate(cfg: Config, progress, t_start: float):
    """The loop. Returns (EpisodeResult, Sim, the SafetyViolation that stopped it or None)."""
    from .sim import ROBOT_MODELS, Sim   # MuJoCo is imported only when an episode runs

    dyn = get_dynamics(cfg.dynamics)
    basis = QuadraticBasis(dyn.n)
    ep = make_episode(cfg, basis.eta)
    N, R, r = cfg.robots, cfg.detection_radius, cfg.safety_distance
    extent = 1.25 * max(float(np.max(np.abs(ep.starts))), float(np.max(np.abs(ep.goals)))) + R
    limits = (cfg.vmax, cfg.turn_rate_max) if cfg.dynamics == "unicycle" else (cfg.vmax, cfg.vmax)
    sim = Sim(ROBOT_MODELS[cfg.dynamics], N, hull_radius=r / 2, timestep=cfg.timestep, half_extent=extent,
              robot_file=Path(cfg.robot_file) if cfg.robot_file else None, ctrl_limits=limits)
    sim.set_pose(ep.starts, ep.headings)
    ctrl = SafeCriticController(dyn, ep.goals, ep.W0, R, r,
                                CriticParams(alpha=cfg.alpha, F=cfg.F, stabiliser=cfg.stabiliser,
                                           stabiliser_margin=cfg.stabiliser_margin),
                                heading_mode=cfg.heading_mode, goal_headings=ep.goal_headings,
                                switch_on_applied=cfg.stabiliser_switch == "applied")
    substeps = int(round(cfg.control_period / cfg.timestep))
    dt = substeps * cfg.timestep
    guard = None
    if cfg.guard:
        reason = check_step_size(r, R, dt, sim.servo_lag(), cfg.vmax, cfg.guard_margin, cfg.timestep,
                                 cfg.turn_rate_max if cfg.dynamics == "unicycle" else None)
        if reason:  # the loaded model's own servo lag (a custom robot_file may differ from the shipped one)
            raise ConfigError(f"guard: this configuration cannot be made safe: {reason}")
        guard = SafetyGuard(r, R, dt, sim.servo_lag(), cfg.vmax, margin=cfg.guard_margin, gamma=cfg.guard_gamma,
                            dynamics=cfg.dynamics, turn_rate_max=cfg.turn_rate_max, timestep=cfg.timestep)
    n_ctrl = int(round(cfg.duration / dt))
    log_every = max(1, int(round(cfg.log_interval / dt)))
    removes = cfg.dynamics == "unicycle"   # Section IV-B: arriving robots leave the scene
    active = np.ones(N, dtype=bool)
    arrival = np.full(N, np.nan)
    # logs preallocated at their final size (trimmed at the end); weights, controls and errors in float32
    # (figures only: 7 significant digits), positions and times in float64 (audits and videos re-read them)
    S = n_ctrl // log_every + 2
    logs = {"time": np.zeros(S), "positions": np.zeros((S, N, 2)),
            "headings": np.zeros((S, N) if sim.has_heading else (S, 0)),
            "weights": np.zeros((S, N, basis.eta), np.float32), "controls": np.zeros((S, N, dyn.m), np.float32),
            "min_distance": np.zeros(S), "max_error": np.zeros(S), "errors": np.zeros((S, N), np.float32),
            "active": np.zeros((S, N), bool)}
    n_log = 0
    auditor = Auditor(r, R, stop_on_violation=cfg.stop_on_violation)
    contacts = 0
    steps = 0
    stopped: SafetyViolation | None = None
    u = np.zeros((N, dyn.m))
    startup = time.perf_counter() - t_start
    bar = _progress_bar(progress, n_ctrl, cfg)
    t_loop = time.perf_counter()
    p = sim.positions()
    for k in range(n_ctrl + 1):
        th = sim.headings()
        z = dyn.state(p, th)
        check_finite("state", z, sim.time())
        if removes:
            arrived = active & (np.linalg.norm(p - ep.goals, axis=1) <= cfg.goal_radius)
            if arrived.any():
                active &= ~arrived
                arrival[arrived] = sim.time()
                sim.deactivate(np.flatnonzero(arrived))
        last = k == n_ctrl or not active.any() or stopped is not None
        if not last:
            u = ctrl.step(z, active, dt)                      # (21), W^ by (23)
            check_finite("control", u, sim.time())
            check_finite("weights", ctrl.W, sim.time())
            if guard is not None:                            # beyond the paper: keep pairs apart between samples
                u, _ = guard.filter(p, u, active, velocities=sim.velocities(), headings=th)
        if k % log_every == 0 or last:
            err = error_norms(z - ctrl.desired(z))            # ||z~_i||
            logs["time"][n_log] = sim.time()
            logs["positions"][n_log] = p
            if sim.has_heading:
                logs["headings"][n_log] = th
            logs["weights"][n_log] = ctrl.W
            logs["controls"][n_log] = u
            logs["min_distance"][n_log] = min_pair_distance(p, active)
            logs["max_error"][n_log] = float(np.max(err[active])) if active.any() else 0.0
            logs["errors"][n_log] = err
            logs["active"][n_log] = active
            n_log += 1
        if last:
            break
        sim.apply(u)
        for _ in range(substeps):
            sim.step()
            steps += 1
            contacts += sim.robot_contacts()
            p_new = sim.positions()
            try:
                auditor.update(sim.time(), p, p_new, active)   # centre and swept distance of every pair
            except SafetyViolation as exc:
                stopped = exc
            p = p_new
            if stopped is not None:
                break
        bad = sim.diverged()
        if bad:
            raise NonFiniteError(f"MuJoCo reported an unstable simulation ({bad}) by t = {sim.time():.6g} s: "
                                 f"the commands were too large for the timestep (max |u| = {np.max(np.abs(u)):.4g})")
        if bar is not None and k % 200 == 0:
            bar.update(min(200, n_ctrl - bar.n))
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
    audit = auditor.summary()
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
        **{k: v for k, v in audit.items() if k != "audited_steps"},
        "robot_contacts": int(contacts),
        "collision_free": bool(contacts == 0 and audit["violations"] == 0),
        "status": "safety_violation" if stopped is not None else "completed",
        "reached": reached,
        "reach_rule": (f"entered the goal region of radius {cfg.goal_radius:g} m" if removes
                       else f"within {cfg.reach_tolerance:g} m of the goal at the end"),
        "all_reached": reached == N,
        "arrival_times": [None if np.isnan(a) else float(a) for a in arrival] if removes else None,
        "final_max_error": float(log["max_error"][-1]),   # the last iteration always logs
        "final_max_goal_distance": float(np.max(final_dist)),
        "wall_seconds": wall,
        "startup_seconds": startup,
        "mujoco_warnings": warnings,
        "speed_limit": cfg.vmax,
        "guard": guard.summary() if guard is not None else None,
    }
    return EpisodeResult(cfg, summary, log), sim, stopped


def _write(result: EpisodeResult, sim, d: Path) -> None:
    """summary.json, config.toml, model.xml and log.npz into directory d."""
    sim.save_xml(d / "model.xml")
    (d / "config.toml").write_text(to_toml(result.config))
    np.savez_compressed(d / "log.npz", **result.log)
    (d / "summary.json").write_text(json.dumps(result.summary, indent=2) + "\n")


def _progress_bar(progress, total: int, cfg: Config):
    if progress is None:
        progress = sys.stderr.isatty() and total > 5000
    if not progress:
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc=f"{cfg.dynamics} x{cfg.robots} seed {cfg.seed}", unit="ctrl", leave=False)
