"""Cost of the sampled-data guard in the episode loop: the compiled guard inside kernel.run against the same guard
stepped from Python once per control step (how every guarded episode ran before), and against no guard.

    python scripts/bench_guard.py                 # N = 10, 100, 1000, both dynamics, 3 repeats
    python scripts/bench_guard.py --robots 10 --repeats 5

Per row: the loop's µs per physics step (the summary's wall_seconds / steps, median of the repeats, the variants
timed alternately in one process) of `critic` (vmax, no guard), `critic-sat` (its guard inside kernel.run) and
`critic-sat` with the guard stepped from Python (the episode built with external = True); antipodal circle,
vmax = 1 m/s, 4 rad/s, 10 ms control period. Numbers in docs/performance.md ("The guard in the loop").
"""

from __future__ import annotations

import argparse
import statistics

import mj_saferl
from mj_saferl.experiments import episode

DURATION = {10: 8.0, 100: 4.0, 1000: 1.0}  # simulated seconds per timed episode


def config(dyn: str, n: int, method: str):
    extra = {"turn_rate_max": 4.0} if dyn == "unicycle" else {}
    radius = {"goal_circle_radius": max(4.0, 0.17 * n)} if n > 10 else {}
    return mj_saferl.resolve(
        dynamics=dyn,
        robots=n,
        method=method,
        scenario="antipodal",
        vmax=1.0,
        control_period=0.01,
        duration=DURATION[n],
        **extra,
        **radius,
    )


def per_step(cfg, python_guard: bool = False) -> float:
    build = episode.build_episode
    if python_guard:  # the Python loop filters every control step (the guard's path before it was compiled in)
        episode.build_episode = lambda cfg, reuse=False: build(cfg, external=True, reuse=reuse)
    try:
        s = mj_saferl.run_episode(cfg, progress=False).summary
    finally:
        episode.build_episode = build
    return 1e6 * s["wall_seconds"] / max(1, s["steps"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", type=int, nargs="+", default=[10, 100, 1000], choices=sorted(DURATION))
    ap.add_argument("--dynamics", nargs="+", default=["integrator", "unicycle"])
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    print(
        "| dynamics | N | critic, no guard (µs / physics step) | critic-sat, guard in kernel.run | "
        "critic-sat, guard from Python | in-loop ÷ no guard | from Python ÷ in-loop |"
    )
    print("|---|---|---|---|---|---|---|")
    for dyn in a.dynamics:
        for n in a.robots:
            variants = {
                "plain": (config(dyn, n, "critic"), False),
                "loop": (config(dyn, n, "critic-sat"), False),
                "python": (config(dyn, n, "critic-sat"), True),
            }
            for cfg, py in variants.values():  # compile / warm
                per_step(cfg, py)
            t: dict[str, list[float]] = {k: [] for k in variants}
            for _ in range(a.repeats):
                for k, (cfg, py) in variants.items():
                    t[k].append(per_step(cfg, py))
            m = {k: statistics.median(v) for k, v in t.items()}
            print(
                f"| {dyn} | {n} | {m['plain']:.1f} | {m['loop']:.1f} | {m['python']:.1f} | "
                f"{m['loop'] / m['plain']:.2f} | {m['python'] / m['loop']:.1f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
