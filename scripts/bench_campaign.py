"""Campaign throughput: episodes per second per core for the N = 10 default campaign, against the episodes'
own loop times.

    .venv/bin/python scripts/bench_campaign.py --seeds 10                 # every mode, 1 worker
    .venv/bin/python scripts/bench_campaign.py --seeds 10 --modes forkserver --workers 2
    .venv/bin/python scripts/bench_campaign.py --seeds 10 --doc           # + the table into docs/performance.md
    .venv/bin/python scripts/bench_campaign.py --stages                   # a fresh process's first-episode costs

The cell is ``mj-saferl campaign``'s default (10 single integrators, the paper scenario, 20 s, the critic). Every
episode's summary ``wall_seconds`` (the stepping loop alone) is recorded next to the task's own time; the figure
is (campaign wall time x workers) / (sum of the loop times): 1.0 would mean nothing but loops ran (target:
<= 1.3). Each mode runs in a fresh Python process of its own (one after the other), timed from just before the
campaign starts (after this script's imports), so each pays what a new ``mj-saferl campaign`` would:

- ``in-process``: ``run_campaign(workers=1)``, the episodes in the calling process (its first episode loads the
  compiled kernel, MuJoCo and numba's target);
- ``cli``: what ``mj-saferl campaign`` does without ``--workers``: the duration estimate (one calibration
  episode per cell, which also loads the kernel), the automatic worker choice, then the campaign;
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

from mj_saferl.experiments.campaign import COLUMNS, LocalBackend, grid, run_campaign, run_task

COLS = {**COLUMNS, "loop_seconds": float, "startup_seconds": float, "pid": int}
MODES = ("in-process", "cli", "forkserver", "spawn")
TARGET = 1.3


def runner(task) -> dict:
    """run_task plus the episode's own loop and startup times and the worker's pid."""
    import os

    row = run_task(task)
    row.update(
        loop_seconds=_LAST.get("wall", float("nan")),
        startup_seconds=_LAST.get("startup", float("nan")),
        pid=os.getpid(),
    )
    return row


_LAST: dict = {}


def _patch() -> None:
    """Record each episode's loop and startup seconds (run_task keeps only its own total)."""
    import mj_saferl.experiments.episode as episode

    orig = episode._simulate

    def simulate(*a, **kw):
        res, sim, stopped = orig(*a, **kw)
        _LAST.update(wall=res.summary["wall_seconds"], startup=res.summary["startup_seconds"])
        return res, sim, stopped

    episode._simulate = simulate


_patch()  # at import, so that worker processes (which import this module to find ``runner``) record too


def one(mode: str, seeds: int, workers: int) -> dict:
    """One campaign of ``mode`` in this process; its figures."""
    cells = {"integrator-N10-paper": {"dynamics": "integrator", "robots": 10, "scenario": "paper"}}
    tasks = grid(cells, range(seeds))
    note = ""
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        if mode == "in-process":
            kw: dict = {"workers": 1}
        elif mode == "cli":
            from mj_saferl.experiments.estimate import estimate_seconds, free_cores, plan_workers

            serial, _ = estimate_seconds(tasks, 1)
            workers, _ = plan_workers(serial, "campaign")
            cores, free, load = free_cores()
            note = (
                f"estimate {serial:.1f} s on one core, load {load:.1f} on {cores} cores -> {workers} "
                f"worker{'s' if workers > 1 else ''}"
            )
            kw = {"workers": workers}
        else:
            kw = {"backend": LocalBackend(workers, mode)}
        rows = run_campaign(tasks, Path(d) / "c", progress=False, runner=runner, columns=COLS, **kw).rows
        wall = time.perf_counter() - t0
    w = 1 if mode == "in-process" else kw.get("workers", workers)
    loops = sum(float(r["loop_seconds"]) for r in rows)
    first: dict = {}
    for r in rows:  # each process's first episode (lowest startup order is not kept: take its largest startup)
        if r["pid"] not in first or r["startup_seconds"] > first[r["pid"]]["startup_seconds"]:
            first[r["pid"]] = r
    steady_rows = [r for r in rows if r is not first[r["pid"]]]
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
    cells = {"integrator-N10-paper": {"dynamics": "integrator", "robots": 10, "scenario": "paper"}}
    for task in grid(cells, range(4)):
        t = time.perf_counter()
        row = runner(task)
        print(f"{task.id}: task {time.perf_counter() - t:.3f} s, of which loop {row['loop_seconds']:.3f} s")
    print(f"load average {os.getloadavg()[0]:.1f}")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--workers", type=int, default=1, help="worker processes of the forkserver and spawn modes")
    ap.add_argument("--modes", nargs="+", choices=MODES, default=list(MODES))
    ap.add_argument("--one", choices=MODES, help=argparse.SUPPRESS)  # internal: run one mode here, print JSON
    ap.add_argument("--doc", action="store_true", help="write the table into docs/performance.md")
    ap.add_argument("--stages", action="store_true", help="only: what a fresh process pays before its first episode")
    a = ap.parse_args(argv)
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
            f"(target <= {TARGET:g}: {'met' if r['ratio'] <= TARGET else 'not met'}); steady {r['steady']:.2f}"
            + (f"; {r['note']}" if r["note"] else ""),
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
