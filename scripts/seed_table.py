"""Seeds 0-9 of the default (or a preset's) scenario for both dynamics: the tables in docs/reproduction.md.

python scripts/seed_table.py                      # defaults: critic-sat with the guard, 1 m/s (and 4 rad/s)
python scripts/seed_table.py --preset paper       # the paper's critic, unbounded (paper-integrator / paper-unicycle)
python scripts/seed_table.py --preset critic      # the paper's critic and law (23), unbounded, with our alpha = 10
"""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ProcessPoolExecutor

import mj_saferl
from mj_saferl.config import PAPER_CONTROLLER


# "critic": (21) with the paper's law (23) and no limits, our other defaults (alpha = 10, ...): the default episode
# before the built-in robot types defaulted to critic-sat (docs/reproduction.md's figures)
PAPER_CRITIC = {**PAPER_CONTROLLER, "learning": "paper"}


def config(dyn: str, seed: int, preset: str):
    """The episode: the defaults of ``dyn`` (or its paper-* preset, or PAPER_CRITIC), violations recorded rather
    than raised."""
    return mj_saferl.resolve(
        dynamics=dyn,
        seed=seed,
        preset=f"paper-{dyn}" if preset == "paper" else None,
        stop_on_violation=False,
        **(PAPER_CRITIC if preset == "critic" else {}),
    )


def one(args):
    dyn, seed, preset = args
    s = mj_saferl.run_episode(config(dyn, seed, preset), progress=False).summary
    return dyn, seed, s


def _limit(v, unit: str) -> str:
    return "none" if v is None else f"{v:g} {unit}"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--preset", choices=["default", "paper", "critic"], default="default")
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--workers", type=int, default=1, help="processes (1: in this process)")
    a = ap.parse_args()
    jobs = [(d, s, a.preset) for d in ("integrator", "unicycle") for s in range(a.seeds)]
    t0 = time.perf_counter()
    if a.workers == 1:
        rows = [one(j) for j in jobs]
    else:
        with ProcessPoolExecutor(a.workers) as ex:
            rows = list(ex.map(one, jobs))
    print(
        "| dynamics | seed | sim s | min distance (m) | min swept (m) | violations | robot contacts | collision-free "
        "| reached | final max error | guard modified | wall s |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for dyn, seed, s in rows:
        guard = (s.get("guard") or {}).get("modified")
        print(
            f"| {dyn} | {seed} | {s['sim_seconds']:.1f} | {s['min_distance']:.3f} | {s['min_swept_distance']:.3f} | "
            f"{s['violations']} | {s['robot_contacts']} | "
            f"{'yes' if s['collision_free'] else 'NO'} | {s['reached']}/{s['robots']} | {s['final_max_error']:.2e} | "
            f"{'-' if guard is None else guard} | {s['wall_seconds']:.2f} |"
        )
    for dyn in ("integrator", "unicycle"):
        sub = [s for d, _, s in rows if d == dyn]
        cfg = config(dyn, 0, a.preset)
        print(
            f"\n{dyn} (method {cfg.method}, vmax {_limit(cfg.vmax, 'm/s')}, turn_rate_max "
            f"{_limit(cfg.turn_rate_max, 'rad/s')}, guard {'on' if cfg.guard else 'off'}, control period "
            f"{cfg.control_period:g} s): collision-free {sum(s['collision_free'] for s in sub)}/{len(sub)}, all "
            f"robots reached in {sum(s['all_reached'] for s in sub)}/{len(sub)} seeds, min distance "
            f"{min(s['min_distance'] for s in sub):.3f} m"
        )
    print(f"\nwall time {time.perf_counter() - t0:.0f} s with {a.workers} worker(s)")


if __name__ == "__main__":
    main()
