"""How long a campaign or comparison will take, said before it starts.

Each distinct (method, dynamics, N, scenario, control period) of the tasks is calibrated by one short episode
(CALIBRATION_SECONDS simulated) on this machine; a task's estimate is its cell's wall time per simulated
second times the task's duration, plus the cell's startup. It is an upper bound for episodes that end early
(``end_when_reached``, unicycles that all arrive) and assumes the calibration's rate holds for the whole episode.
"""

from __future__ import annotations

import dataclasses
import time

CALIBRATION_SECONDS = 0.5  # simulated seconds of each calibration episode
# wall seconds before worker processes run their first episode: the fork server's start (a fresh interpreter that
# imports the package, MuJoCo and numba and loads the compiled kernel once; docs/performance.md, measured 2-5 s
# on the 2 shared cores of this project's machine). The process that ran the estimate has paid it already.
WORKER_STARTUP_SECONDS = 3.0


def _key(cfg) -> tuple:
    # (the guard and the speed limits change the cost per simulated second: campaign modes differ in them)
    return (
        cfg.method,
        cfg.dynamics,
        cfg.robots,
        cfg.scenario,
        cfg.control_period,
        cfg.timestep,
        cfg.guard,
        cfg.vmax,
        cfg.turn_rate_max,
    )


def estimate_seconds(tasks, workers: int = 1) -> tuple[float, int]:
    """(estimated wall seconds of ``tasks`` on ``workers`` parallel workers, number of cells calibrated)."""
    from ..config import resolve
    from .campaign import Task
    from .episode import run_episode

    rates: dict[tuple, tuple[float, float]] = {}
    total = 0.0
    for t in tasks:
        cfg = resolve(**Task.from_any(t).config)
        k = _key(cfg)
        if k not in rates:
            short = dataclasses.replace(
                cfg, duration=max(CALIBRATION_SECONDS, cfg.control_period), stop_on_violation=False
            )
            t0 = time.perf_counter()
            try:
                s = run_episode(short, progress=False).summary
                if s["startup_seconds"] > 1.0:  # this process loaded (or compiled) the kernel: once, not per episode
                    s = run_episode(short, progress=False).summary
                rates[k] = (s["wall_seconds"] / max(s["sim_seconds"], 1e-9), s["startup_seconds"])
            except Exception:  # noqa: BLE001 - the campaign itself will report it; estimate from wall time
                rates[k] = ((time.perf_counter() - t0) / short.duration, 0.0)
        per_s, start = rates[k]
        total += start + per_s * cfg.duration
    return total / max(1, int(workers)), len(rates)


def choose_workers(serial_seconds: float, cores: int, startup: float = WORKER_STARTUP_SECONDS) -> int:
    """The worker count of ``--workers`` left unset: 1 (the episodes run in this process, which the estimate has
    warmed) when ``cores`` worker processes would not finish sooner, i.e. when the estimated one-core work
    ``serial_seconds`` <= startup + serial_seconds / cores (<=> serial_seconds <= startup * cores / (cores - 1));
    else ``cores``."""
    cores = max(1, int(cores))
    if cores == 1 or serial_seconds <= startup * cores / (cores - 1):
        return 1
    return cores


def in_process_note(serial_seconds: float, cores: int, what: str, startup: float = WORKER_STARTUP_SECONDS) -> str:
    """The line that says why the episodes run in this process (see :func:`choose_workers`)."""
    return (
        f"{what}: running the episodes in this process: their estimated {serial_seconds:.1f} s on one core would "
        f"not finish sooner on {cores} worker processes, which take ~{startup:g} s to start (--workers N to use N)"
    )


def describe(n_tasks: int, seconds: float, cells: int, workers: int, what: str) -> str:
    if seconds < 90:
        d = f"{seconds:.0f} s"
    elif seconds < 5400:
        d = f"{seconds / 60:.1f} min"
    else:
        d = f"{seconds / 3600:.1f} h"
    return (
        f"{what}: {n_tasks} episodes on {workers} worker{'s' if workers != 1 else ''}, estimated at most {d} "
        f"(calibrated on {CALIBRATION_SECONDS:g} s of each of {cells} cell{'s' if cells != 1 else ''}; "
        "episodes that end when every robot arrives take less; finished ones are skipped)"
    )
