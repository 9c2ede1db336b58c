"""Seeds 0-9 of the default (or a preset's) scenario for both dynamics: the table in docs/reproduction.md.

python scripts/seed_table.py                      # defaults
python scripts/seed_table.py --preset paper       # the paper's parameters (paper-integrator / paper-unicycle)
"""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ProcessPoolExecutor

import mj_saferl


def one(args):
    dyn, seed, preset = args
    cfg = mj_saferl.resolve(
        dynamics=dyn,
        seed=seed,
        preset=f"paper-{dyn}" if preset == "paper" else None,
        stop_on_violation=False,
        learning="paper",
    )  # the paper's law (23), not the default
    s = mj_saferl.run_episode(cfg, progress=False).summary
    return dyn, seed, s


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--preset", choices=["default", "paper"], default="default")
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args()
    jobs = [(d, s, a.preset) for d in ("integrator", "unicycle") for s in range(a.seeds)]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(a.workers) as ex:
        rows = list(ex.map(one, jobs))
    print(
        "| dynamics | seed | sim s | min distance (m) | min swept (m) | violations | robot contacts | collision-free "
        "| reached | final max error | wall s |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for dyn, seed, s in rows:
        print(
            f"| {dyn} | {seed} | {s['sim_seconds']:.1f} | {s['min_distance']:.3f} | {s['min_swept_distance']:.3f} | "
            f"{s['violations']} | {s['robot_contacts']} | "
            f"{'yes' if s['collision_free'] else 'NO'} | {s['reached']}/{s['robots']} | {s['final_max_error']:.2e} | "
            f"{s['wall_seconds']:.2f} |"
        )
    for dyn in ("integrator", "unicycle"):
        sub = [s for d, _, s in rows if d == dyn]
        print(
            f"\n{dyn}: collision-free {sum(s['collision_free'] for s in sub)}/{len(sub)}, all robots reached in "
            f"{sum(s['all_reached'] for s in sub)}/{len(sub)} seeds, min distance {min(s['min_distance'] for s in sub):.3f} m"
        )
    print(f"\nwall time {time.perf_counter() - t0:.0f} s with {a.workers} workers")


if __name__ == "__main__":
    main()
