"""Campaign throughput: episodes per second per core for the N = 10 default campaign, against the episodes'
own loop times.

    .venv/bin/python scripts/bench_campaign.py                    # 20 seeds, 1 and 2 workers
    .venv/bin/python scripts/bench_campaign.py --seeds 10 --workers 2

The cell is ``mj-saferl campaign``'s default (10 single integrators, the paper scenario, 20 s, the critic).
Every episode's summary ``wall_seconds`` (the stepping loop alone) is recorded next to the task's own time; the
figure is (campaign wall time x workers) / (sum of the loop times): 1.0 would mean nothing but loops ran
(target: <= 1.3). Worker start-up (process spawn, imports, loading the compiled kernel) is included.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

from mj_saferl.experiments.campaign import COLUMNS, grid, run_campaign, run_task

COLS = {**COLUMNS, "loop_seconds": float, "startup_seconds": float}


def runner(task) -> dict:
    """run_task plus the episode's own loop and startup times."""
    row = run_task(task)
    row.update(loop_seconds=_LAST.get("wall", float("nan")), startup_seconds=_LAST.get("startup", float("nan")))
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


_patch()  # at import, so that spawned workers (which import this module to find ``runner``) record too


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    a = ap.parse_args(argv)
    cells = {"integrator-N10-paper": {"dynamics": "integrator", "robots": 10, "scenario": "paper"}}
    tasks = grid(cells, range(a.seeds))
    for w in a.workers:
        with tempfile.TemporaryDirectory() as d:
            t0 = time.perf_counter()
            res = run_campaign(tasks, Path(d) / "c", workers=w, progress=False, runner=runner, columns=COLS)
            wall = time.perf_counter() - t0
            rows = res.rows
        loops = sum(float(r["loop_seconds"]) for r in rows)
        tasks_s = sum(float(r["wall_seconds"]) for r in rows)
        starts = sum(float(r["startup_seconds"]) for r in rows)
        first = max(float(r["startup_seconds"]) for r in rows)  # the process that loads the compiled kernel
        print(
            f"workers {w}: {len(rows)} episodes in {wall:.2f} s = {len(rows) / wall / w:.3f} episodes/s per core; "
            f"largest single startup {first:.2f} s (loading the compiled kernel); "
            f"sum of loop times {loops:.2f} s, of episode startups {starts:.2f} s, of task times {tasks_s:.2f} s; "
            f"wall x workers / loops = {wall * w / loops:.2f} (target <= 1.3)",
            flush=True,
        )


if __name__ == "__main__":
    sys.exit(main())
