"""Where an integrator method's cost J is lost, by phase (docs/saturation.md, round 5).

    python scripts/sat_phase_split.py antipodal,crossing,dense-random,paper 100,101,102,103 [OVERRIDES] [METHODS] [N]
    python scripts/sat_phase_split.py crossing 100 '{}' critic-sat,orca 50

Per robot, J = int (||z~||^2 + ||u||^2) dt (metrics.cost_J) is split against the cost-to-go of a lone robot that
drives straight at 1 m/s, V_id(r) = r^3 / 3 + r: on each logged segment the excess is J_seg - (V_id(r_k) -
V_id(r_k+1)), which sums exactly to J - V_id(r_0) (+ V_id(r_end)). Segments are "goal" (r < 0.5 m), "near" (else,
a neighbour within 0.5 m) or "free"; "close" is the part of "near" with a neighbour within CLOSE = 0.2 m (critic-sat's
range of (10), round 6), t_close its seconds. In "near": slow = int (r^2 + 1)(1 - |v|) dt (time lost to speed, v from the
positions), dir = int (r^2 + 1)(|v| - progress) dt (to not heading at the goal), sav = int (1 - ||u||^2) dt (the
effort saved). Means over robots and seeds. Settings as compare's (1 m/s, 10 ms, 60 s ending on arrival).
"""

from __future__ import annotations

import json
import sys

import numpy as np

from mj_saferl.experiments import metrics as M
from sat_cost_split import trajectory  # scripts/ (sys.path[0] when run as a script): compare's episode settings

GOAL = 0.5  # m: the final approach
NEAR = 0.5  # m: a neighbour this close makes a segment an interaction
CLOSE = 0.2  # m: ... and this close, inside critic-sat's range of (10) for integrators


def v_id(r):
    return r**3 / 3 + r


def split(method: str, scenario: str, seed: int, robots: int = 10, **overrides) -> dict:
    _, res, tr, held = trajectory(method, scenario, seed, robots, **overrides)
    e = tr.e
    u2 = np.sum(np.asarray(tr.u[:-1], float) ** 2, axis=2)
    ex = (u2 + 0.5 * (e[:-1] ** 2 + e[1:] ** 2)) * held - (v_id(e[:-1]) - v_id(e[1:])) * (held > 0)
    p = tr.p[:-1]
    d = np.linalg.norm(p[:, :, None, :] - p[:, None, :, :], axis=3)
    d[:, np.arange(d.shape[1]), np.arange(d.shape[1])] = np.inf
    goal = e[:-1] < GOAL
    near = ~goal & (d.min(axis=2) < NEAR)
    close = ~goal & (d.min(axis=2) < CLOSE)
    free = ~goal & ~near
    dt = np.diff(tr.t)[:, None]
    v = np.linalg.norm(np.diff(tr.p, axis=0), axis=2) / dt
    progress = -(e[1:] - e[:-1]) / dt
    w = (e[:-1] ** 2 + 1) * held * near
    return {
        "J": M.cost_J(tr).mean(),
        "ideal": v_id(e[0]).mean(),
        "excess": ex.sum(0).mean(),
        "goal": (ex * goal).sum(0).mean(),
        "near": (ex * near).sum(0).mean(),
        "free": (ex * free).sum(0).mean(),
        "close": (ex * close).sum(0).mean(),
        "t_close": (held * close).sum(0).mean(),
        "t_near": (held * near).sum(0).mean(),
        "slow": (w * (1 - v)).sum(0).mean(),
        "dir": (w * (v - progress)).sum(0).mean(),
        "sav": ((1 - u2) * held * near).sum(0).mean(),
        "reached": bool(res.summary["all_reached"]),
    }


def main(argv: list[str]) -> None:
    scenarios, seeds = argv[0].split(","), [int(s) for s in argv[1].split(",")]
    overrides = json.loads(argv[2]) if len(argv) > 2 else {}
    methods = argv[3].split(",") if len(argv) > 3 else ["critic-sat", "orca"]
    robots = int(argv[4]) if len(argv) > 4 else 10
    for scenario in scenarios:
        for method in methods:
            rows = [split(method, scenario, s, robots, **(overrides if method != "orca" else {})) for s in seeds]
            m = {k: float(np.mean([r[k] for r in rows])) for k in rows[0] if k != "reached"}
            print(
                f"{scenario:12s} {method:10s} " + " ".join(f"{k}={v:.3f}" for k, v in m.items())
                + f" reached={sum(r['reached'] for r in rows)}/{len(rows)}",
                flush=True,
            )  # fmt: skip


if __name__ == "__main__":
    main(sys.argv[1:])
