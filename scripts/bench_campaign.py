"""Campaign throughput: episodes per second per core for the N = 10 default campaign, against the episodes'
own loop times.

    .venv/bin/python scripts/bench_campaign.py                            # every mode, 20 seeds, 1 worker
    .venv/bin/python scripts/bench_campaign.py --seeds 10 --modes forkserver --workers 2
    .venv/bin/python scripts/bench_campaign.py --doc                      # + the table into docs/performance.md
    .venv/bin/python scripts/bench_campaign.py --stages                   # a fresh process's first-episode costs

The campaign is ``mj-saferl campaign``'s default (``default_tasks``: 10 single integrators, the paper scenario, 20 s,
mode paper, i.e. the paper's critic without limits; 20 seeds unless --seeds). Every episode's summary
``wall_seconds`` (the stepping loop alone) is recorded next to the task's own time; the figure is (campaign wall
time x workers) / (sum of the loop times): 1.0 would mean nothing but loops ran (target: <= 1.3). Each mode runs in
a fresh Python process of its own (one after the other), timed from just before the campaign starts (after this
script's imports), so each pays what a new ``mj-saferl campaign`` would:

- ``in-process``: ``run_campaign(workers=1)``, the episodes in the calling process (its first episode loads the
  compiled kernel, MuJoCo and numba's target);
- ``cli``: what ``mj-saferl campaign`` does without ``--workers``: the duration estimate (``estimate.calibrate``: a
  short calibration episode, which also loads the kernel, then the cell's first task in full, kept as its row), the
  automatic worker choice, then the campaign of the other tasks;
- ``forkserver`` / ``spawn``: ``--workers`` local worker processes forked from one warmed server / spawned
  (each imports and loads the kernel itself).

"steady" leaves out the first episode of each process (its startup), i.e. what a long campaign tends to.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from mj_saferl.experiments.campaign import COLUMNS, LocalBackend, grid, mode_overrides, run_campaign, run_task

COLS = {**COLUMNS, "loop_seconds": float, "startup_seconds": float, "pid": int}
MODES = ("in-process", "cli", "forkserver", "spawn")
TARGET = 1.3


def _times(result) -> dict:
    """The episode's own loop and startup seconds (run_task keeps only its own total), as extra columns."""
    return {"loop_seconds": result.summary["wall_seconds"], "startup_seconds": result.summary["startup_seconds"]}


def runner(task) -> dict:
    """run_task plus the episode's own loop and startup times and the worker's pid."""
    import os

    row = {"loop_seconds": float("nan"), "startup_seconds": float("nan"), **run_task(task, metrics=_times)}
    row["pid"] = os.getpid()
    return row


def default_tasks(seeds: int) -> list:
    """The tasks of ``mj-saferl campaign --seeds SEEDS`` without other options (its one default cell: integrator,
    N = 10, the paper scenario, mode paper; tests/test_campaign.py checks that they are the command's)."""
    from mj_saferl.cli import cell_name

    dyn, n, scenario, mode = "integrator", 10, "paper", "paper"
    over = {"dynamics": dyn, "robots": n, "scenario": scenario, **mode_overrides(mode, dyn)}
    return grid({cell_name(dyn, n, scenario, mode): over}, range(seeds))


def one(mode: str, seeds: int, workers: int) -> dict:
    """One campaign of ``mode`` in this process; its figures."""
    tasks = default_tasks(seeds)
    note = ""
    first: dict = {}
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        if mode == "in-process":
            kw: dict = {"workers": 1}
        elif mode == "cli":
            from mj_saferl.experiments.estimate import calibrate, free_cores, plan_workers

            est = calibrate(tasks, runner)  # as cli._print_estimate: its first episode kept, then the worker choice
            workers, _ = plan_workers(est.remaining, "campaign")
            cores, free, load = free_cores()
            note = (
                f"estimate {est.seconds:.1f} s on one core, load {load:.1f} on {cores} cores -> {workers} "
                f"worker{'s' if workers > 1 else ''}"
            )
            kw = {"workers": workers}
            first = est.rows
        else:
            kw = {"backend": LocalBackend(workers, mode)}
        rows = run_campaign(
            tasks, Path(d) / "c", progress=False, runner=runner, columns=COLS, done_rows=first, **kw
        ).rows
        wall = time.perf_counter() - t0
    w = 1 if mode == "in-process" else kw.get("workers", workers)
    loops = sum(float(r["loop_seconds"]) for r in rows)
    firsts: dict = {}
    for r in rows:  # each process's first episode (lowest startup order is not kept: take its largest startup)
        if r["pid"] not in firsts or r["startup_seconds"] > firsts[r["pid"]]["startup_seconds"]:
            firsts[r["pid"]] = r
    steady_rows = [r for r in rows if r is not firsts[r["pid"]]]
    steady = sum(float(r["wall_seconds"]) for r in steady_rows) / max(
        1e-9, sum(float(r["loop_seconds"]) for r in steady_rows)
    )
    return {
        "mode": mode,
        "workers": w,
        "episodes": len(rows),
        "errors": sum(bool(r["error"]) for r in rows),
        "wall": wall,
        "loops": loops,
        "startup_max": max(float(r["startup_seconds"]) for r in rows),
        "ratio": wall * w / loops,
        "steady": steady,
        "note": note,
        # where the rest went (1 worker): outside the tasks (the estimate's short calibration, the campaign's own
        # work), in the first task beyond its loop (the process's one-time loading), in the others beyond theirs
        "outside_tasks": wall * w - sum(float(r["wall_seconds"]) for r in rows),
        "first_extra": sum(float(r["wall_seconds"]) - float(r["loop_seconds"]) for r in firsts.values()),
        "other_extra": sum(float(r["wall_seconds"]) - float(r["loop_seconds"]) for r in steady_rows),
    }


def stages() -> None:
    """What a fresh process pays before its first episode, stage by stage (run in a process of its own): the
    package's MuJoCo import, numba's CPU-target set-up (what numba's first load of any compiled function runs),
    then four episodes of the default cell (the first loads kernel.run from numba's cache)."""
    import os

    from mj_saferl.core import kernel  # noqa: F401 - imports numba, as `import mj_saferl.experiments.campaign` does

    t = time.perf_counter()
    import mj_saferl.sim  # noqa: F401 - MuJoCo (and, through it, glfw and cffi)

    print(f"import mj_saferl.sim (MuJoCo): {time.perf_counter() - t:.3f} s")
    from numba.core.registry import cpu_target

    t = time.perf_counter()
    cpu_target.target_context.refresh()  # numba.np.arraymath imports scipy.linalg here (BLAS check)
    print(f"numba's CPU target set-up: {time.perf_counter() - t:.3f} s")
    for task in default_tasks(4):
        t = time.perf_counter()
        row = runner(task)
        print(f"{task.id}: task {time.perf_counter() - t:.3f} s, of which loop {row['loop_seconds']:.3f} s")
    print(f"load average {os.getloadavg()[0]:.1f}")


def _byte_compile() -> None:
    """Write the package's .pyc files first, as installing it does (pip byte-compiles): with
    PYTHONDONTWRITEBYTECODE set (this project's sessions) every fresh process would compile mj_saferl's modules
    from source again, ~0.1-0.2 s of a first episode that no installed copy pays."""
    import compileall

    import mj_saferl

    compileall.compile_dir(str(Path(mj_saferl.__file__).parent), quiet=1)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=20, help="episodes (default 20: the default campaign's)")
    ap.add_argument("--workers", type=int, default=1, help="worker processes of the forkserver and spawn modes")
    ap.add_argument("--modes", nargs="+", choices=MODES, default=list(MODES))
    ap.add_argument("--one", choices=MODES, help=argparse.SUPPRESS)  # internal: run one mode here, print JSON
    ap.add_argument("--doc", action="store_true", help="write the table into docs/performance.md")
    ap.add_argument("--stages", action="store_true", help="only: what a fresh process pays before its first episode")
    a = ap.parse_args(argv)
    if not a.one:
        _byte_compile()
    if a.stages:
        stages()
        return
    if a.one:
        print(json.dumps(one(a.one, a.seeds, a.workers)))
        return
    results = []
    for mode in a.modes:
        out = subprocess.run(
            [sys.executable, __file__, "--one", mode, "--seeds", str(a.seeds), "--workers", str(a.workers)],
            check=True,
            capture_output=True,
            text=True,
        ).stdout
        r = json.loads(out.strip().splitlines()[-1])
        results.append(r)
        print(
            f"{mode}: {r['episodes']} episodes ({r['errors']} errors) on {r['workers']} worker(s) in {r['wall']:.2f} s "
            f"= {r['episodes'] / r['wall'] / r['workers']:.3f} episodes/s per core; sum of loop times {r['loops']:.2f} s; "
            f"largest startup {r['startup_max']:.2f} s; wall x workers / loops = {r['ratio']:.2f} "
            f"(target <= {TARGET:g}: {'met' if r['ratio'] <= TARGET else 'not met'}); steady {r['steady']:.2f}; "
            f"outside the tasks {r['outside_tasks']:.2f} s, first task's extra {r['first_extra']:.2f} s, the others' "
            f"{r['other_extra']:.2f} s" + (f"; {r['note']}" if r["note"] else ""),
            flush=True,
        )
    lines = [
        "| mode | workers | wall | episodes/s per core | sum of loop times | largest startup | wall × workers / loops "
        "| steady |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        lines.append(
            f"| {r['mode']}{' (' + r['note'] + ')' if r['note'] else ''} | {r['workers']} | {r['wall']:.2f} s "
            f"| {r['episodes'] / r['wall'] / r['workers']:.3f} | {r['loops']:.2f} s | {r['startup_max']:.2f} s "
            f"| {r['ratio']:.2f} ({'met' if r['ratio'] <= TARGET else 'not met'}) | {r['steady']:.2f} |"
        )
    table = "\n".join(lines)
    print("\n" + table)
    if a.doc:
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        from bench_env import DOC, write_block

        text = Path(DOC).read_text()
        start, end = "<!-- campaign -->", "<!-- /campaign -->"
        block = text[text.index(start) + len(start) : text.index(end)] if start in text and end in text else ""
        marker = "<!-- table -->"
        if marker in block:
            head, rest = block.split(marker, 1)
            tail = rest.split("<!-- /table -->", 1)[1] if "<!-- /table -->" in rest else ""
            new = f"{head.strip()}\n\n{marker}\n{table}\n<!-- /table -->\n\n{tail.strip()}"
        else:
            new = f"{block.strip()}\n\n{marker}\n{table}\n<!-- /table -->"
        write_block(DOC, "campaign", new)
        print(f"wrote {DOC}")


if __name__ == "__main__":
    sys.exit(main())
