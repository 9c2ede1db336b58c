"""The safety campaign behind docs/safety.md (make campaign): dynamics x N x mode cells.

Cells: dynamics in {integrator, unicycle} x N in {10, 50} x mode in {paper (the controller alone),
vmax (speed limit 2 m/s, unicycle turn rate 4 rad/s, as actuator ctrlrange), guard (vmax + the
sampled-data safety layer), sat (critic-sat, the saturation-aware critic, at the same limits with the guard)}. Each cell runs randomised "paper" episodes (random starts, goals on the circle, seeded W^(0) and headings) -- 1000 in the N = 10 guard cells, 200
elsewhere, the closest start pair placed 1.05 r to 2 r apart -- plus 50 episodes of each adversarial layout (head-on pairs, antipodal swap, crossing
streams). Episode length is capped (goal reaching is reported, but safety is the point): 20 s for
N = 10 integrators, 40 s for N = 10 unicycles (they also end when all arrived), 6 s for N = 50 (most N = 50 robots are still on their way).

    python scripts/campaign.py --out runs/campaign            # the full campaign (resumable)
    python scripts/campaign.py --out runs/slice --scale 0.02  # a quick slice
Prints the markdown table of docs/safety.md.
"""

from __future__ import annotations

import argparse
import time

from mj_saferl.experiments.campaign import Task, mode_overrides, run_campaign

DURATION = {("integrator", 10): 20.0, ("unicycle", 10): 40.0, ("integrator", 50): 6.0, ("unicycle", 50): 6.0}
ADVERSARIAL = ("head-on", "antipodal", "crossing")
R_SAFE = 0.1  # r of every cell (the default)
CONTROL_PERIOD = 0.002  # s, the default, for the guard's share of robot-steps


def tasks(scale: float = 1.0) -> list[Task]:
    out = []
    for dyn in ("integrator", "unicycle"):
        for n in (10, 50):
            for mode in ("paper", "vmax", "guard", "sat"):
                cell = f"{dyn}-N{n}-{mode}"
                base = {"dynamics": dyn, "robots": n, "duration": DURATION[dyn, n], **mode_overrides(mode, dyn)}
                k = 1000 if (n == 10 and mode == "guard") else 200
                for s in range(max(1, round(k * scale))):
                    # the closest start pair sweeps 1.05 r .. 2 r over the seeds
                    close = round(R_SAFE * (1.05 + 0.95 * (s % 20) / 19), 6)
                    out.append(
                        Task(f"{cell}/paper/s{s}", cell, {**base, "scenario": "paper", "seed": s, "close_start": close})
                    )
                for sc in ADVERSARIAL:
                    for s in range(max(1, round(50 * scale))):
                        out.append(Task(f"{cell}/{sc}/s{s}", cell, {**base, "scenario": sc, "seed": s}))
    return out


def interleaved(ts: list[Task]) -> list[Task]:
    """Round-robin over the cells, so a campaign cut short still covers every cell evenly."""
    rank: dict[str, int] = {}
    keyed = []
    for t in ts:
        rank[t.cell] = rank.get(t.cell, -1) + 1
        keyed.append((rank[t.cell], t))
    return [t for _, t in sorted(keyed, key=lambda kt: kt[0])]


def table(rows: list[dict]) -> str:
    cells: dict[str, list[dict]] = {}
    for r in rows:
        cells.setdefault(r["cell"], []).append(r)
    lines = [
        "| cell | episodes | unsafe episodes | violations (pair-steps) | robot contacts | MuJoCo warnings | "
        "diverged / non-finite | other errors | all reached | min swept distance (m) | guard changed the command "
        "(share of robot-steps, incl. the speed clip) |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    order = {"paper": 0, "vmax": 1, "guard": 2, "sat": 3}

    def key(cell: str):  # "<dynamics>-N<n>[-<scenario>]-<mode>"
        parts = cell.split("-")
        n = parts[1][1:] if len(parts) > 1 else ""
        return parts[0], int(n) if n.isdigit() else 0, "-".join(parts[2:-1]), order.get(parts[-1], 9), cell

    for cell, rs in sorted(cells.items(), key=lambda kv: key(kv[0])):
        unsafe = sum(
            1
            for r in rs
            if r["collision_free"] is False or "SafetyViolation" in r["error"] or "PotentialUndefined" in r["error"]
        )
        nonfinite = sum(1 for r in rs if "NonFiniteError" in r["error"])
        other = sum(
            1
            for r in rs
            if r["error"]
            and not any(k in r["error"] for k in ("SafetyViolation", "PotentialUndefined", "NonFiniteError"))
        )
        viol = sum(int(r["violations"] or 0) for r in rs)
        contacts = sum(int(r["robot_contacts"] or 0) for r in rs)
        warns = sum(int(r["mujoco_warnings"] or 0) for r in rs)
        reached = sum(1 for r in rs if r["all_reached"] is True)
        swept = [r["min_swept_distance"] for r in rs if r["min_swept_distance"] not in ("", None)]
        acted = [
            int(r["guard_modified"]) / max(1.0, r["robots"] * r["sim_seconds"] / CONTROL_PERIOD)
            for r in rs
            if r["guard_modified"] not in ("", None) and r["sim_seconds"]
        ]
        lines.append(
            f"| {cell} | {len(rs)} | {unsafe} | {viol} | {contacts} | {warns} | {nonfinite} | {other} | "
            f"{reached}/{len(rs)} | {f'{min(swept):.3f}' if swept else '-'} | "
            f"{f'{100 * sum(acted) / len(acted):.1f} %' if acted else '-'} |"
        )
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="runs/campaign")
    ap.add_argument("--scale", type=float, default=1.0, help="fraction of the episodes per cell (slices)")
    ap.add_argument("--workers", type=int, default=None)
    a = ap.parse_args()
    t0 = time.perf_counter()
    res = run_campaign(interleaved(tasks(a.scale)), a.out, workers=a.workers)
    print(table(res.rows))
    print(
        f"\n{len(res.rows)} episodes ({len(res.ran)} run now, {len(res.skipped)} resumed) in "
        f"{time.perf_counter() - t0:.0f} s wall"
    )


if __name__ == "__main__":
    main()
