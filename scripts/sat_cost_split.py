"""Where critic-sat's cost J and makespan go, against ORCA, on the same integrator episodes (docs/saturation.md).

    python scripts/sat_cost_split.py antipodal,crossing,dense-random,paper 100,101,102,103,104
    python scripts/sat_cost_split.py crossing 100,101 '{"repulsion_radius": 0.5}'      # critic-sat overrides

Per scenario and method, means over the seeds of the per-robot means: J = Jz + Ju (int ||z~||^2 dt and
int ||u||^2 dt, metrics.cost_J's two terms), "ideal" = d^3 / 3 + d (J of a lone robot driving straight at
1 m/s from d = ||z~(0)||), delay = arrival - d (s), makespan, and the seconds lost while farther than 0.3 m
from the goal to driving slower than vmax (slow: int (1 - ||u||) dt) and to not heading at the goal
(dir: int (||u|| - progress rate) dt); the closest pair (min swept, m) and the episodes that all arrived.
Settings as `compare`'s (vmax = 1 m/s, 10 ms, 60 s ending on arrival); one process, a few seconds an episode.
"""

from __future__ import annotations

import json
import sys

import numpy as np

from mj_saferl.config import resolve
from mj_saferl.experiments import metrics as M
from mj_saferl.experiments.episode import run_episode

FAR = 0.3  # m: slow / dir count only farther than this from the goal (the final approach excluded)


def trajectory(method: str, scenario: str, seed: int, robots: int = 10, **overrides):
    """One integrator episode with compare's settings: (cfg, its result, the log's trajectory, the held times)."""
    cfg = resolve(
        dynamics="integrator", method=method, scenario=scenario, robots=robots, seed=seed, vmax=1.0,
        stop_on_violation=False, duration=60.0, end_when_reached=True, control_period=0.01, **overrides,
    )  # fmt: skip
    res = run_episode(cfg)
    tr = M._traj(res.log)
    return cfg, res, tr, M._held(tr)


def split(method: str, scenario: str, seed: int, robots: int = 10, **overrides) -> dict:
    cfg, res, tr, held = trajectory(method, scenario, seed, robots, **overrides)
    e2 = tr.e**2
    Jz = np.sum(0.5 * (e2[:-1] + e2[1:]) * held, axis=0)
    Ju = M.control_effort(tr)
    d0 = tr.e[0]
    out = tr.e > cfg.reach_tolerance
    S = len(tr.t)
    last = np.where(out.any(axis=0), S - np.argmax(out[::-1], axis=0), 0)
    arrival = np.where(~out[-1], tr.t[np.minimum(last, S - 1)], np.nan)
    dt = np.diff(tr.t)[:, None]
    speed = np.linalg.norm(np.asarray(tr.u[:-1], float), axis=2)
    far = tr.e[:-1] > FAR
    progress = -(tr.e[1:] - tr.e[:-1]) / dt
    return {
        "J": float((Jz + Ju).mean()),
        "Jz": float(Jz.mean()),
        "Ju": float(Ju.mean()),
        "ideal": float((d0**3 / 3 + d0).mean()),
        "delay": float(np.nanmean(arrival - d0)),
        "makespan": float(np.nanmax(arrival)),
        "slow": float(np.sum((1.0 - speed) * far * dt, axis=0).mean()),
        "dir": float(np.sum((speed - progress) * far * dt, axis=0).mean()),
        "min_swept": float(res.summary["min_swept_distance"]),
        "all_reached": bool(res.summary["all_reached"]),
    }


def main(argv: list[str]) -> None:
    scenarios, seeds = argv[0].split(","), [int(s) for s in argv[1].split(",")]
    overrides = json.loads(argv[2]) if len(argv) > 2 else {}
    for scenario in scenarios:
        for method in ("critic-sat", "orca"):
            rows = [split(method, scenario, s, **(overrides if method != "orca" else {})) for s in seeds]
            m = {k: float(np.mean([r[k] for r in rows])) for k in ("J", "Jz", "Ju", "ideal", "delay", "makespan")}
            m.update({k: float(np.mean([r[k] for r in rows])) for k in ("slow", "dir")})
            print(
                f"{scenario:12s} {method:10s} J={m['J']:8.2f} Jz={m['Jz']:8.2f} Ju={m['Ju']:6.2f} "
                f"ideal={m['ideal']:8.2f} delay={m['delay']:5.2f} makespan={m['makespan']:6.2f} "
                f"slow={m['slow']:5.2f} dir={m['dir']:5.2f} min_swept={min(r['min_swept'] for r in rows):.3f} "
                f"all_reached={sum(r['all_reached'] for r in rows)}/{len(rows)}",
                flush=True,
            )


if __name__ == "__main__":
    main(sys.argv[1:])
