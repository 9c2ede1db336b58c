"""How long a campaign or comparison will take, said before it starts.

Each distinct (method, dynamics, N, scenario, control period, guard, limits) of the tasks is a cell, calibrated on
this machine by a short episode (CALIBRATION_SECONDS simulated; the first one of a process also loads MuJoCo, numba
and the compiled kernel, which the campaign's episodes in this process then need not load again). A cell whose
episodes that short run puts at or under FULL_EPISODE_SECONDS of wall time each, when a ``runner`` is given
(``mj-saferl campaign``), is calibrated by running its first task in full: its row is kept (the campaign does not
run it again) and its time, unless its row has an error (which may have ended it early), is the estimate of each of
the cell's other tasks. The other cells are extrapolated: the short run's loop time per simulated second times the
task's duration, plus its time outside the loop, where the short run is repeated 4x longer (up to the task's
duration) while its loop takes under MIN_LOOP_SECONDS (a loop of a few ms is mostly scheduling noise on a loaded
machine). Extrapolation overstates episodes that end early (``end_when_reached``, unicycles that all arrive).
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from typing import Callable

CALIBRATION_SECONDS = 0.5  # simulated seconds of each short calibration episode
# wall seconds per episode (by the short calibration) up to which a cell's first task runs in full as its calibration
# (the time is not lost: the campaign keeps the row); above it, the cell's estimate is extrapolated from the short run
FULL_EPISODE_SECONDS = 2.0
REPEAT_STARTUP_SECONDS = 0.05  # a short run whose startup took longer loaded something once (MuJoCo, the kernel)
# a loop of a few ms is at the mercy of the scheduler (the default cell's 0.5 s, 2-6 ms, measured 0.0045 and 0.0129
# s per simulated second in turn at load ~5): shorter short runs are repeated 4x longer, at most MAX_SHORT_RUNS runs
MIN_LOOP_SECONDS = 0.05
MAX_SHORT_RUNS = 5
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


@dataclasses.dataclass
class Estimate:
    """seconds: estimated one-core wall seconds of all the tasks (those of ``rows`` at what they took);
    remaining: of the tasks not in ``rows``; cells: cells calibrated; full: of them, by a whole first episode;
    rows: task id -> row of the tasks run in full here (through the runner), for the campaign to keep."""

    seconds: float
    remaining: float
    cells: int
    full: int = 0
    rows: dict = dataclasses.field(default_factory=dict)


@dataclasses.dataclass
class _Cell:
    overhead: float  # wall seconds of an episode outside its loop (warm: set-up, summary)
    per_s: float  # loop wall seconds per simulated second
    duration: float = 0.0  # simulated seconds of the task run in full (0: none)
    task_seconds: float = 0.0  # what that task took

    def seconds(self, duration: float) -> float:
        if self.duration > 0:  # scaled to the task's own duration (the cell's tasks usually share it)
            return self.overhead + max(0.0, self.task_seconds - self.overhead) * duration / self.duration
        return self.overhead + self.per_s * duration


def _short_run(cfg, warm_only: bool = True) -> tuple[float, float, bool]:
    """(wall seconds outside the loop, loop seconds per simulated second, whether this process had loaded what an
    episode needs before) of a short episode of cfg; with ``warm_only`` a run that loaded something (MuJoCo, the
    kernel) is repeated, and a run whose loop took under MIN_LOOP_SECONDS is repeated 4x longer (up to the task's
    duration); else its time outside the loop leaves the loading out (its startup) but for the build."""
    from .episode import run_episode

    duration = max(CALIBRATION_SECONDS, cfg.control_period)
    warm = False
    for _ in range(MAX_SHORT_RUNS):
        short = dataclasses.replace(cfg, duration=duration, stop_on_violation=False)
        t0 = time.perf_counter()
        s = run_episode(short, progress=False, reuse=True).summary  # reuse: as the campaign's episodes here do
        outside = max(s["startup_seconds"], time.perf_counter() - t0 - s["wall_seconds"])  # (set-up, summary)
        per_s = s["wall_seconds"] / max(s["sim_seconds"], 1e-9)
        if not warm and s["startup_seconds"] > REPEAT_STARTUP_SECONDS:  # it loaded (or compiled) something, once
            warm = True
            if not warm_only:
                return outside - s["startup_seconds"], per_s, False
            continue
        warm = True
        if not warm_only or s["wall_seconds"] >= MIN_LOOP_SECONDS or duration >= cfg.duration:
            break
        duration = min(cfg.duration, 4 * duration)
    return outside, per_s, True


def calibrate(tasks, runner: Callable | None = None) -> Estimate:
    """The estimate of ``tasks`` on one core (see the module's docstring). runner: ``fn(Task) -> row`` (the
    campaign's, e.g. :func:`~mj_saferl.experiments.campaign.run_task`): with it, a cheap cell's first task runs in
    full and its row is returned in ``Estimate.rows``; without it every cell is extrapolated from its short run."""
    from ..config import resolve
    from .campaign import Task

    cells: dict[tuple, _Cell] = {}
    rows: dict[str, dict] = {}
    total = remaining = 0.0
    for t in tasks:
        task = Task.from_any(t)
        cfg = resolve(**task.config)
        k = _key(cfg)
        if k not in cells:
            t0 = time.perf_counter()
            try:
                cells[k] = _Cell(*_short_run(cfg, warm_only=runner is None)[:2])
                full = runner is not None and cells[k].seconds(cfg.duration) <= FULL_EPISODE_SECONDS
                if runner is not None and not full:  # warm, and longer while its loop is short, before giving up
                    cells[k] = _Cell(*_short_run(cfg)[:2])
                    full = cells[k].seconds(cfg.duration) <= FULL_EPISODE_SECONDS
            except Exception:  # noqa: BLE001 - the campaign itself will report it; estimate from wall time
                cells[k] = _Cell(0.0, (time.perf_counter() - t0) / max(CALIBRATION_SECONDS, cfg.control_period))
                full = False
            if full:
                t0 = time.perf_counter()
                try:
                    row = runner(task)  # type: ignore[misc]
                except Exception:  # noqa: BLE001 - not kept: the campaign runs the task and records what it raises
                    row = None
                took = time.perf_counter() - t0
                if isinstance(row, dict) and not row.get("error"):  # (an error may have ended it early)
                    cells[k].duration, cells[k].task_seconds = cfg.duration, took
                if isinstance(row, dict):
                    rows[task.id] = row
                    total += took
                    continue
        s = cells[k].seconds(cfg.duration)
        total += s
        remaining += s
    return Estimate(total, remaining, len(cells), sum(c.duration > 0 for c in cells.values()), rows)


def estimate_seconds(tasks, workers: int = 1) -> tuple[float, int]:
    """(estimated wall seconds of ``tasks`` on ``workers`` parallel workers, number of cells calibrated); every
    cell extrapolated from its short run (:func:`calibrate` without a runner)."""
    e = calibrate(tasks)
    return e.seconds / max(1, int(workers)), e.cells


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


def describe(n_tasks: int, seconds: float, cells: int, workers: int, what: str, done: int = 0, full: int = 0) -> str:
    """The estimate's line. n_tasks: the episodes still to run (``done``: those the directory holds already);
    seconds: their estimated wall time on ``workers``; full: of the ``cells``, those calibrated by their first
    episode (run, and kept, by the estimate)."""
    if seconds < 10:
        d = f"{seconds:.1f} s"
    elif seconds < 90:
        d = f"{seconds:.0f} s"
    elif seconds < 5400:
        d = f"{seconds / 60:.1f} min"
    else:
        d = f"{seconds / 3600:.1f} h"
    short = cells - full
    how = []
    if full:
        how.append(f"the first episode of {'each of ' if full > 1 else ''}{full} cell{'s' if full != 1 else ''}, kept")
    if short:
        how.append(
            f"a short episode of {'each of ' if short > 1 else ''}{short}{' more' if full else ''} "
            f"cell{'s' if short != 1 else ''}; episodes that end when every robot arrives take less"
        )
    return (
        f"{what}: {n_tasks} episodes{f' ({done} more already done)' if done else ''} on {workers} "
        f"worker{'s' if workers != 1 else ''}, estimated {d} (calibrated on {' and on '.join(how)})"
    )
