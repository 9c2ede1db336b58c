"""Obstacles' cost: the full episode loop per physics step against mj_step alone at N = 100 with 100 box
obstacles (the warehouse scenario's 49 shelves plus 51 boxes on a ring around it), same scene, same process.

    python scripts/bench_obstacles.py [--repeats 5]

Prints the medians and the ratio (target: <= 1.5), and the same for N = 100 without obstacles (the paper
layout) for reference. Timings on a shared machine vary; only the ratio measured in one run is meaningful.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import mujoco  # noqa: E402

import mj_saferl  # noqa: E402
from mj_saferl.experiments.episode import _simulate  # noqa: E402
from mj_saferl.scenarios.warehouse import shelves as warehouse_shelves  # noqa: E402

N, STEPS, TARGET = 100, 2000, 1.5


def ring_boxes(cfg, count: int) -> list[dict]:
    _, (hx, hy) = warehouse_shelves(cfg)
    rho = math.hypot(hx, hy) + 2.0
    return [
        {
            "kind": "box",
            "centre": [rho * math.cos(2 * math.pi * k / count), rho * math.sin(2 * math.pi * k / count)],
            "half_sizes": [0.3, 0.2],
            "yaw": 2 * math.pi * k / count,
        }
        for k in range(count)
    ]


def config(with_obstacles: bool, steps: int):
    base = dict(
        robots=N, duration=steps * 0.002, stop_on_violation=False, vmax=1.0, method="critic"
    )  # (not critic-sat)
    if not with_obstacles:
        return mj_saferl.resolve(**base)
    # the compiled loop as measured before the scenario declared its roadmap (which steers from Python) and R_o
    base.update(waypoints="none", obstacle_detection_radius=mj_saferl.resolve(**base).detection_radius)
    cfg = mj_saferl.resolve(scenario="warehouse", **base)
    shelves = len(warehouse_shelves(cfg)[0])
    return mj_saferl.resolve(scenario="warehouse", obstacles=ring_boxes(cfg, 100 - shelves), **base)


def bench(with_obstacles: bool, repeats: int) -> dict:
    _simulate(config(with_obstacles, STEPS // 4), False, time.perf_counter())  # warm-up (compiles)
    loop, phys = [], []
    for _ in range(repeats):
        res, sim, _ = _simulate(config(with_obstacles, STEPS), False, time.perf_counter())
        loop.append(res.summary["wall_seconds"] / res.summary["steps"])
        mujoco.mj_step(sim.model, sim.data, STEPS // 10)
        t = time.perf_counter()
        mujoco.mj_step(sim.model, sim.data, STEPS)
        phys.append((time.perf_counter() - t) / STEPS)
    lm, pm = statistics.median(loop), statistics.median(phys)
    return dict(
        obstacles=res.summary["obstacles"],
        loop=lm,
        phys=pm,
        ratio=lm / pm,
        collision_free=res.summary["collision_free"],
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    a = ap.parse_args(argv)
    print(f"N = {N}, {STEPS} physics steps per block, median of {a.repeats}")
    print("| scene | obstacles | loop µs/step | mj_step µs/step | loop ÷ mj_step | target |")
    print("|---|---|---|---|---|---|")
    for w in (True, False):
        b = bench(w, a.repeats)
        tgt = f"≤ {TARGET} ({'met' if b['ratio'] <= TARGET else 'NOT met'})" if w else "—"
        print(
            f"| {'warehouse + ring' if w else 'paper'} | {b['obstacles']} | {b['loop'] * 1e6:.1f} | "
            f"{b['phys'] * 1e6:.1f} | {b['ratio']:.2f} | {tgt} |"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
