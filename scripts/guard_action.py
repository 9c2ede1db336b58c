"""How often the sampled-data guard acts behind critic-sat: per cell, summed over seeds, the robot-steps whose
command a pair constraint changed, the largest change, infeasible solves (stdout, one line per cell).

    python scripts/guard_action.py --seeds 5 --robots 10

(vmax = 1 m/s, 4 rad/s, 10 ms control period, 60 s cap ending when every robot has arrived: the comparison's
settings; "modified" also counts commands the speed bound alone changed, e.g. by round-off at the disc.)
"""

from __future__ import annotations

import argparse

import mj_saferl
from mj_saferl.experiments.compare import settings


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--robots", type=int, default=10)
    ap.add_argument("--dynamics", default="integrator,unicycle")
    ap.add_argument("--scenarios", default="paper,antipodal,crossing,dense-random")
    a = ap.parse_args()
    for dyn in a.dynamics.split(","):
        for sc in a.scenarios.split(","):
            tot = {"calls": 0, "robot_steps": 0, "modified": 0, "constrained": 0, "infeasible": 0, "max_change": 0.0}
            for seed in range(a.seeds):
                over = {
                    **settings(),
                    "control_period": 0.01,
                    "method": "critic-sat",
                    "dynamics": dyn,
                    "scenario": sc,
                    "robots": a.robots,
                    "seed": seed,
                }
                if dyn == "unicycle":
                    over["turn_rate_max"] = 4.0
                res = mj_saferl.run_episode(mj_saferl.resolve(**over))
                g = res.summary["guard"]
                tot["calls"] += g["calls"]
                tot["robot_steps"] += g["calls"] * a.robots
                for k in ("modified", "constrained", "infeasible"):
                    tot[k] += g[k]
                tot["max_change"] = max(tot["max_change"], g["max_change"])
            print(
                f"{dyn} N={a.robots} {sc} seeds 0-{a.seeds - 1}: guard calls {tot['calls']}, constrained "
                f"{tot['constrained']} robot-steps ({100 * tot['constrained'] / tot['robot_steps']:.3f} %), modified "
                f"{tot['modified']}, infeasible {tot['infeasible']}, max change {tot['max_change']:.3g}",
                flush=True,
            )


if __name__ == "__main__":
    main()
