"""docs/comparison.md from the two comparison runs (N = 10 with 100 seeds, N = 50 with 20 seeds).

    python scripts/comparison_doc.py --runs runs/compare-n10 runs/compare-n50

The runs come from (both dynamics, every method, the four scenarios; see docs/comparison.md):

    mj-saferl compare --methods critic,critic+guard,potential-optimal,orca,cbf \\
        --scenarios paper,antipodal,crossing,dense-random --robots 10 --dynamics integrator,unicycle \\
        --seeds 100 --set control_period=0.01 --out runs/compare-n10
    (the same with --robots 50 --seeds 20 --out runs/compare-n50)

Writes the summary table (per dynamics x N x scenario x method: success, episodes with a violation,
deadlocks, errors, worst min distance, mean makespan and cost), copies the plots to docs/figures/ and
appends each run's full report. The reading at the top is READING below, written for the runs of
2026-12-13; rewrite it when the numbers change.
"""

from __future__ import annotations

import argparse
import math
import shutil
from collections import defaultdict
from pathlib import Path

from mj_saferl.experiments.campaign import read_results
from mj_saferl.experiments.compare import columns
from mj_saferl.methods import METHODS

ROOT = Path(__file__).resolve().parent.parent
READING = ROOT / "scripts" / "comparison_reading.md"


def _mean(xs):
    xs = [x for x in xs if isinstance(x, float) and math.isfinite(x)]
    return sum(xs) / len(xs) if xs else float("nan")


def summary_table(rows) -> list[str]:
    groups = defaultdict(lambda: defaultdict(list))
    for r in rows:
        groups[(r["dynamics"], r["robots"], r["scenario"])][r["method"]].append(r)
    out = [
        "| dynamics | N | scenario | method | success | violating episodes | deadlocks | errors | "
        "worst min distance (m) | worst min swept (m) | mean makespan (s) | mean J | wall / sim s |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    order = list(METHODS)
    for (d, n, sc), by in groups.items():
        for m, rs in sorted(by.items(), key=lambda kv: order.index(kv[0]) if kv[0] in order else len(order)):
            k = len(rs)
            md = min((r["min_distance"] for r in rs if isinstance(r["min_distance"], float)), default=float("nan"))
            ms = min(
                (r["min_swept_distance"] for r in rs if isinstance(r["min_swept_distance"], float)),
                default=float("nan"),
            )
            out.append(
                f"| {d} | {n} | {sc} | {m} | {sum(bool(r['success']) for r in rs)}/{k} | "
                f"{sum(1 for r in rs if (r['violations'] or 0) > 0)} | {sum(bool(r['deadlock']) for r in rs)} | "
                f"{sum(bool(r['error']) for r in rs)} | {md:.3f} | {ms:.3f} | {_mean([r['makespan'] for r in rs]):.2f} | "
                f"{_mean([r['cost_J'] for r in rs]):.4g} | {_mean([r['wall_per_sim_second'] for r in rs]):.4f} |"
            )
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", nargs="+", type=Path, default=[ROOT / "runs/compare-n10", ROOT / "runs/compare-n50"])
    a = ap.parse_args()
    figs = ROOT / "docs" / "figures"
    parts, full = [], []
    for run in a.runs:
        rows = read_results(run, columns())
        parts += summary_table(rows)[0 if not parts else 2 :]
        report = (run / "report.md").read_text().splitlines()
        tag = run.name
        for png in ("success_rate.png", "makespan.png", "min_distance.png"):
            shutil.copy(run / png, figs / f"{tag}_{png}")
        body = [
            ln.replace("](success_rate.png)", f"](figures/{tag}_success_rate.png)")
            .replace("](makespan.png)", f"](figures/{tag}_makespan.png)")
            .replace("](min_distance.png)", f"](figures/{tag}_min_distance.png)")
            for ln in report[1:]
        ]
        full += [f"## Full report: `{run.relative_to(ROOT) if run.is_relative_to(ROOT) else run}`", ""]
        full += [("#" + ln) if ln.startswith("## ") else ln for ln in body]
        full += [
            "",
            f"![success rate](figures/{tag}_success_rate.png)",
            f"![makespan](figures/{tag}_makespan.png)",
            f"![min distance](figures/{tag}_min_distance.png)",
            "",
        ]
    doc = ROOT / "docs" / "comparison.md"
    doc.write_text(
        "\n".join(
            [
                READING.read_text().rstrip(),
                "",
                "## Summary",
                "",
                "Worst min distance / swept = the smallest over the cell's episodes (r = 0.1 m); "
                "makespan and J averaged over the episodes where they are finite.",
                "",
                *parts,
                "",
                *full,
            ]
        )
        + "\n"
    )
    print(f"wrote {doc}")


if __name__ == "__main__":
    main()
