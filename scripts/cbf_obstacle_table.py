"""The round-5 obstacle rows of docs/obstacles.md (cbf and critic+guard, N = 10) from comparison runs (markdown
on stdout).

    python scripts/cbf_obstacle_table.py runs/cbf-obst-n10 [--ref runs/lead-orca-obst-n10]

Per dynamics x scenario x method: episodes, success, episodes with a robot-robot / robot-obstacle violation,
MuJoCo contacts of both kinds (summed over episodes), the worst (smallest) swept distance between robots and
from a robot to an obstacle surface, the mean makespan over the successes and its ratio to the reference
method's (ORCA's, same cells), deadlocks, errors, how often the guard changed a command (critic+guard:
robot-steps modified / robot-steps), and the failing seeds (seed:robots home). Then every episode with a
violation or a contact, by seed.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections import defaultdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mj_saferl.experiments.campaign import read_results  # noqa: E402
from mj_saferl.experiments.compare import columns  # noqa: E402

CONTROL_PERIOD = 0.01  # s, the runs' --set control_period
ORDER = {"integrator": 0, "unicycle": 1}


def _mean(xs) -> float:
    xs = [x for x in xs if isinstance(x, float) and math.isfinite(x)]
    return sum(xs) / len(xs) if xs else math.nan


def _worst(rs, col) -> float:
    xs = [r[col] for r in rs if isinstance(r[col], float) and math.isfinite(r[col])]
    return min(xs) if xs else math.nan


def _n(x) -> int:
    return int(x or 0)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", help="comparison directories (mj-saferl compare --out)")
    ap.add_argument("--ref", help="a comparison run of the reference method (makespan ratio)")
    ap.add_argument("--ref-method", default="orca")
    a = ap.parse_args(argv)
    cells: dict = defaultdict(lambda: defaultdict(list))
    for run in a.runs:
        for r in read_results(run, columns()):
            cells[(r["dynamics"], r["scenario"])][r["method"]].append(r)
    ref: dict = defaultdict(list)
    if a.ref:
        for r in read_results(a.ref, columns()):
            if r["method"] == a.ref_method and r["success"]:
                ref[(r["dynamics"], r["scenario"])].append(r["makespan"])
    print(
        "| dynamics | scenario | method | episodes | success | violating episodes, robot-robot / robot-obstacle | "
        "contacts, robot-robot / robot-obstacle | worst swept distance, robots / to an obstacle (m) | "
        "mean makespan (s) | ÷ ORCA | deadlocks | errors | guard acted | failing seeds (seed:robots home) |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    events = []
    for key in sorted(cells, key=lambda k: (ORDER.get(k[0], 9), k[1])):
        for m in sorted(cells[key]):
            rs = sorted(cells[key][m], key=lambda r: int(r["seed"]))
            ok = [r for r in rs if r["success"]]
            ms, ref_ms = _mean([r["makespan"] for r in ok]), _mean(ref.get(key, []))
            ratio = f"{ms / ref_ms:.2f}" if math.isfinite(ms) and math.isfinite(ref_ms) else "–"
            mean = f"{ms:.2f}" if math.isfinite(ms) else "–"
            steps = sum(round(r["sim_seconds"] / CONTROL_PERIOD) * r["robots"] for r in rs if r["sim_seconds"])
            mod = [r["guard_modified"] for r in rs if r["guard_modified"] is not None]
            guard = f"{100 * sum(int(x) for x in mod) / steps:.2f} %" if mod and steps else "–"
            fails = " ".join(f"s{r['seed']}:{_n(r['reached'])}" for r in rs if not r["success"]) or "-"
            for r in rs:
                if (
                    _n(r["violations"])
                    or _n(r["obstacle_violations"])
                    or _n(r["robot_contacts"])
                    or _n(r["obstacle_contacts"])
                ):
                    events.append((key, m, r))
            print(
                f"| {key[0]} | {key[1]} | {m} | {len(rs)} | {len(ok)}/{len(rs)} | "
                f"{sum(1 for r in rs if _n(r['violations']))} / {sum(1 for r in rs if _n(r['obstacle_violations']))} | "
                f"{sum(_n(r['robot_contacts']) for r in rs)} / {sum(_n(r['obstacle_contacts']) for r in rs)} | "
                f"{_worst(rs, 'min_swept_distance'):.3f} / {_worst(rs, 'min_obstacle_swept_distance'):.3f} | "
                f"{mean} | {ratio} | {sum(1 for r in rs if r['deadlock'])} | {sum(1 for r in rs if r['error'])} | "
                f"{guard} | {fails} |"
            )
    print()
    for key, m, r in events:
        print(
            f"- {key[0]} {key[1]} {m} seed {r['seed']}: violations {_n(r['violations'])} robot-robot, "
            f"{_n(r['obstacle_violations'])} robot-obstacle; contacts {_n(r['robot_contacts'])} / "
            f"{_n(r['obstacle_contacts'])}; swept {r['min_swept_distance']:.4f} / {r['min_obstacle_swept_distance']:.4f} m"
        )
    if not events:
        print("No episode with a violation or a contact.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
