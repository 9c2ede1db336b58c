"""The critic-sat vs ORCA table of docs/comparison.md from comparison runs (markdown on stdout).

    python scripts/comparison_sat.py runs/sat-uni-n10 runs/sat-int-n10 runs/sat-n50:5 runs/sat-n100 runs/sat-n250

(RUN:K keeps the seeds below K of RUN.) The runs come from the commands of docs/comparison.md, "critic-sat".

Per dynamics x N x scenario: each method's success, episodes with a violation, MuJoCo contacts, deadlocks,
errors, worst swept distance, mean makespan (over successful episodes) and its ratio to ORCA's, mean J, and
for critic-sat how often the guard changed a command (robot-steps modified / robot-steps); then every
critic-sat miss with its seed, fraction at goal and deadlock flag.
"""

from __future__ import annotations

import math
import sys
from collections import defaultdict

from mj_saferl.experiments.campaign import read_results
from mj_saferl.experiments.compare import columns

NEW, REF = "critic-sat", "orca"
CONTROL_PERIOD = 0.01


def _mean(xs):
    xs = [x for x in xs if isinstance(x, float) and math.isfinite(x)]
    return sum(xs) / len(xs) if xs else float("nan")


def main(runs) -> None:
    rows = []
    for run in runs:  # RUN or RUN:K (only seeds below K, e.g. a comparison resumed with fewer --seeds)
        path, _, k = run.rpartition(":") if run.rpartition(":")[2].isdigit() else (run, "", "")
        rows += [r for r in read_results(path, columns()) if not k or int(r["seed"]) < int(k)]
    cells = defaultdict(lambda: defaultdict(list))
    for r in rows:
        cells[(r["dynamics"], r["robots"], r["scenario"])][r["method"]].append(r)
    print(
        "| dynamics | N | scenario | method | success | violating episodes | contacts | deadlocks | errors | "
        "worst min swept (m) | mean makespan (s) | ÷ ORCA | mean J | guard acted |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    misses = []
    order = {"integrator": 0, "unicycle": 1}
    for key in sorted(cells, key=lambda k: (k[1], order.get(k[0], 9), k[2])):
        g = cells[key]
        ref_ms = _mean([r["makespan"] for r in g.get(REF, []) if r["success"]])
        for m in (NEW, REF):
            rs = g.get(m, [])
            if not rs:
                continue
            ok = [r for r in rs if r["success"]]
            ms = _mean([r["makespan"] for r in ok])
            swept = min((r["min_swept_distance"] for r in rs if r["min_swept_distance"] is not None), default=math.nan)
            guard = "–"
            if m == NEW:
                steps = sum(round(r["sim_seconds"] / CONTROL_PERIOD) * r["robots"] for r in rs if r["sim_seconds"])
                mod = sum(int(r["guard_modified"] or 0) for r in rs)
                guard = f"{100 * mod / steps:.2f} %" if steps else "–"
                misses += [(key, r) for r in rs if not r["success"]]
            ratio = f"{ms / ref_ms:.2f}" if m == NEW and math.isfinite(ms) and math.isfinite(ref_ms) else "–"
            print(
                f"| {key[0]} | {key[1]} | {key[2]} | {m} | {len(ok)}/{len(rs)} | "
                f"{sum(int(r['violations'] or 0) > 0 for r in rs)} | {sum(int(r['robot_contacts'] or 0) for r in rs)} | "
                f"{sum(r['deadlock'] is True for r in rs)} | {sum(bool(r['error']) for r in rs)} | {swept:.3f} | "
                f"{ms:.2f} | {ratio} | {_mean([r['cost_J'] for r in rs]):.4g} | {guard} |"
            )
    print()
    if misses:
        print("critic-sat misses (seed: fraction of robots at their goal at the 60 s cap, deadlock flag):")
        print()
        for (dyn, n, sc), r in misses:
            print(
                f"- {dyn} N = {n} {sc}, seed {r['seed']}: {r['fraction_at_goal']:.2f} at goal, "
                f"deadlock {'flagged at %.1f s' % r['deadlock_time'] if r['deadlock'] else 'not flagged'}"
                + (f", error {r['error']}" if r["error"] else "")
            )


if __name__ == "__main__":
    main(sys.argv[1:])
