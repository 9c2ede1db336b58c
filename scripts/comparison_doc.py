"""docs/comparison.md's tables from the comparison runs (N = 10 with 100 seeds, N = 50 with 20 seeds).

    python scripts/comparison_doc.py --runs runs/compare-n10 runs/compare-n50 [--method-run cbf=runs/cbf-n10]

The runs come from (both dynamics, every method, the four scenarios; see docs/comparison.md):

    mj-saferl compare --methods critic,critic+guard,potential-optimal,orca,cbf \\
        --scenarios paper,antipodal,crossing,dense-random --robots 10 --dynamics integrator,unicycle \\
        --seeds 100 --set control_period=0.01 --out runs/compare-n10
    (the same with --robots 50 --seeds 20 --out runs/compare-n50)

Everything of docs/comparison.md above its "## Summary" heading is hand-written and kept as it is; the script
rewrites the rest: the summary table (per dynamics x N x scenario x method: success, episodes with a violation,
deadlocks, errors, worst min distance, mean makespan and cost), the plots copied to docs/figures/ and each run's
full report. ``--method-run METHOD=RUN`` (repeatable) takes METHOD's rows of the summary from RUN instead, for
the cells RUN holds (a method re-measured alone after a change of its defaults), says so under the table and
appends RUN's report after the others.

    python scripts/comparison_doc.py --pair RUN:METHOD RUN:METHOD [RUN:METHOD ...]

prints (and writes nowhere) a table of the first METHOD against the second on the seeds both ran, per cell
(dynamics, N, scenario); the second METHOD's rows may come from several runs (e.g. the integrator and the
unicycle run of ORCA): success of each, mean makespan and mean J over the seeds where both succeeded, their
ratio, and each one's closest swept approach.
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
DOC = ROOT / "docs" / "comparison.md"
SUMMARY = "## Summary"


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


def pair_table(a_rows, a_method: str, b_rows, b_method: str) -> list[str]:
    """a_method against b_method on the seeds both ran, per (dynamics, N, scenario) cell; see the docstring."""
    key = lambda r: (r["dynamics"], r["robots"], r["scenario"])  # noqa: E731
    A = {(*key(r), r["seed"]): r for r in a_rows if r["method"] == a_method}
    B = {(*key(r), r["seed"]): r for r in b_rows if r["method"] == b_method}
    out = [
        f"| dynamics | N | scenario | seeds | {a_method} success | {b_method} success | makespan s "
        f"({a_method} / {b_method}, both succeeded) | ratio | J ({a_method} / {b_method}) | closest swept m |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for cell in sorted({k[:3] for k in A} & {k[:3] for k in B}, key=str):
        seeds = sorted(k[3] for k in A if k[:3] == cell and k in B)
        ra, rb = [A[(*cell, s)] for s in seeds], [B[(*cell, s)] for s in seeds]
        both = [(x, y) for x, y in zip(ra, rb) if x["success"] and y["success"]]
        ma, mb = _mean([x["makespan"] for x, _ in both]), _mean([y["makespan"] for _, y in both])
        ja, jb = _mean([x["cost_J"] for x, _ in both]), _mean([y["cost_J"] for _, y in both])
        da, db = (min(r["min_swept_distance"] for r in rs) for rs in (ra, rb))
        out.append(
            f"| {cell[0]} | {cell[1]} | {cell[2]} | {seeds[0]}–{seeds[-1]} ({len(seeds)}) | "
            f"{sum(bool(r['success']) for r in ra)}/{len(ra)} | {sum(bool(r['success']) for r in rb)}/{len(rb)} | "
            f"{ma:.2f} / {mb:.2f} | {ma / mb:.2f} | {ja:.4g} / {jb:.4g} | {da:.3f} / {db:.3f} |"
        )
    return out


def _run_method(text: str) -> tuple[Path, str]:
    run, sep, method = text.rpartition(":")
    if not sep or not run:
        raise SystemExit(f"--pair: got {text!r}, expected RUN:METHOD")
    return Path(run), method


def replace_method(rows, method: str, new_rows) -> tuple[list, list]:
    """rows with METHOD's rows of the cells (dynamics, N, scenario) that new_rows hold replaced by new_rows'
    METHOD rows. Returns (rows, the replaced cells)."""
    cell = lambda r: (r["dynamics"], r["robots"], r["scenario"])  # noqa: E731
    mine = [r for r in new_rows if r["method"] == method]
    cells = sorted({cell(r) for r in mine}, key=str)
    out, done = [], set()
    for r in rows:
        c = cell(r)
        if r["method"] == method and c in cells:
            if c not in done:  # the new rows take the place of the old ones in the table's order
                out += [m for m in mine if cell(m) == c]
                done.add(c)
            continue
        out.append(r)
    out += [m for m in mine if cell(m) not in done]
    return out, cells


def _report(run: Path, figs: Path) -> list[str]:
    """RUN's report.md as a section of the doc, its plots copied to docs/figures/RUN-NAME_*.png."""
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
    full = [f"## Full report: `{run.relative_to(ROOT) if run.is_relative_to(ROOT) else run}`", ""]
    full += [("#" + ln) if ln.startswith("## ") else ln for ln in body]
    full += [
        "",
        f"![success rate](figures/{tag}_success_rate.png)",
        f"![makespan](figures/{tag}_makespan.png)",
        f"![min distance](figures/{tag}_min_distance.png)",
        "",
    ]
    return full


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", nargs="+", type=Path, default=[ROOT / "runs/compare-n10", ROOT / "runs/compare-n50"])
    ap.add_argument(
        "--method-run",
        action="append",
        default=[],
        metavar="METHOD=RUN",
        help="take METHOD's summary rows from RUN (the cells RUN holds)",
    )
    ap.add_argument("--pair", nargs="+", metavar="RUN:METHOD", help="print a paired table (see above), write nothing")
    a = ap.parse_args()
    if a.pair:
        if len(a.pair) < 2:
            raise SystemExit(f"--pair: got {len(a.pair)} RUN:METHOD, expected at least 2")
        (run_a, meth_a), rest = _run_method(a.pair[0]), [_run_method(t) for t in a.pair[1:]]
        if len({m for _, m in rest}) != 1:
            raise SystemExit(f"--pair: got methods {sorted({m for _, m in rest})} after the first, expected one")
        b_rows = [r for run, _ in rest for r in read_results(run, columns())]
        print("\n".join(pair_table(read_results(run_a, columns()), meth_a, b_rows, rest[0][1])))
        return
    overrides = []
    for item in a.method_run:
        method, sep, run = item.partition("=")
        if not sep or method not in METHODS:
            raise SystemExit(f"--method-run: got {item!r}, expected METHOD=RUN with METHOD one of {', '.join(METHODS)}")
        overrides.append((method, Path(run)))
    text = DOC.read_text()
    if SUMMARY not in text.splitlines():
        raise SystemExit(f"{DOC}: no line {SUMMARY!r}, expected the hand-written part to end there")
    head = text[: text.index("\n" + SUMMARY + "\n")]
    figs = ROOT / "docs" / "figures"
    parts, full, notes = [], [], []
    for run in a.runs:
        rows = read_results(run, columns())
        for method, other in overrides:
            rows, cells = replace_method(rows, method, read_results(other, columns()))
            if cells:
                n = sorted({c[1] for c in cells})
                notes.append(
                    f"`{method}` rows at N = {', '.join(map(str, n))}: from `{other.name}` (its report below)."
                )
        parts += summary_table(rows)[0 if not parts else 2 :]
        full += _report(run, figs)
    for _, other in overrides:
        full += _report(other, figs)
    DOC.write_text(
        "\n".join(
            [
                head.rstrip(),
                "",
                SUMMARY,
                "",
                "Worst min distance / swept = the smallest over the cell's episodes (r = 0.1 m); "
                "makespan and J averaged over the episodes where they are finite.",
                "",
                *parts,
                *([""] + notes if notes else []),
                "",
                *full,
            ]
        )
        + "\n"
    )
    print(f"wrote {DOC}")


if __name__ == "__main__":
    main()
