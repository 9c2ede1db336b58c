"""How long a campaign or comparison will take, said before it starts.

Each distinct (method, dynamics, N, scenario, control period) of the tasks is calibrated by one short episode
(CALIBRATION_SECONDS simulated) on this machine; a task's estimate is its cell's wall time per simulated
second times the task's duration, plus the cell's startup. It is an upper bound for episodes that end early
(``end_when_reached``, unicycles that all arrive) and assumes the calibration's rate holds for the whole episode.
"""

from __future__ import annotations

import dataclasses
import math
import os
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


def free_cores(cores: int | None = None, load: float | None = None) -> tuple[int, int, float]:
    """(cores this process may run on, how many of them the machine's load leaves free, the 1-minute load
    average). Free = cores - load rounded, at least 1: on a machine whose cores other jobs keep busy a second
    worker process only slows every episode down (docs/performance.md: 2 workers at load ~5 on 2 cores took
    20 s where one process took 15 s). The caller's own share of the load is small (an estimate of a few
    seconds adds ~0.05 to a 1-minute average) and is not subtracted."""
    if cores is None:
        cores = os.cpu_count() or 1
        try:
            cores = min(cores, len(os.sched_getaffinity(0)))
        except (AttributeError, OSError):
            pass
    if load is None:
        try:
            load = os.getloadavg()[0]
        except (AttributeError, OSError):  # not every platform has it: assume an idle machine
            load = 0.0
    cores = max(1, int(cores))
    free = max(1, min(cores, int(math.floor(cores - load + 0.5))))
    return cores, free, float(load)


def plan_workers(serial_seconds: float, what: str, cores: int | None = None, load: float | None = None):
    """The worker count of ``--workers`` left unset and the line that says why, when it is not every core (None
    otherwise): :func:`choose_workers` on the cores the load leaves free (:func:`free_cores`)."""
    total, free, load = free_cores(cores, load)
    workers = choose_workers(serial_seconds, free)
    if workers == total:
        return workers, None
    if workers == 1 and choose_workers(serial_seconds, total) == 1:  # the load does not matter: too little work
        return 1, in_process_note(serial_seconds, total, what)
    where = "in this process" if workers == 1 else f"on {workers} worker processes"
    return workers, (
        f"{what}: running the episodes {where}: the load average {load:.1f} leaves {free} of this machine's "
        f"{total} cores free (--workers N to use N)"
    )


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


def describe(n_tasks: int, seconds: float, cells: int, workers: int, what: str, done: int = 0) -> str:
    """The estimate's line. n_tasks: the episodes still to run (``done``: those the directory holds already)."""
    if seconds < 90:
        d = f"{seconds:.0f} s"
    elif seconds < 5400:
        d = f"{seconds / 60:.1f} min"
    else:
        d = f"{seconds / 3600:.1f} h"
    return (
        f"{what}: {n_tasks} episodes{f' ({done} more already done)' if done else ''} on {workers} "
        f"worker{'s' if workers != 1 else ''}, estimated at most {d} "
        f"(calibrated on {CALIBRATION_SECONDS:g} s of each of {cells} cell{'s' if cells != 1 else ''}; "
        "episodes that end when every robot arrives take less)"
    )
