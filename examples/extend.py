"""The three extensions of examples/userext/ through an episode, a spawn campaign and a video:

PYTHONPATH=examples python examples/extend.py runs/extend
"""

import sys
from pathlib import Path

import mj_saferl
from mj_saferl.campaign import Task, run_campaign
from mj_saferl.testing import check_method

if __name__ == "__main__":
    out = Path(sys.argv[1] if len(sys.argv) > 1 else "runs/extend")
    from userext.brake import Brake

    check_method(Brake)
    cfg = mj_saferl.resolve(dynamics="userext.drifter:ROBOT", scenario="userext.ring:layout", robots=4, duration=2.0)
    res = mj_saferl.run_episode(cfg, out=out / "drifter", overwrite=True)
    print("drifter on the ring:", res.summary["collision_free"], res.summary["reached"], "reached")
    tasks = [
        Task(
            f"{m}/s{s}",
            m,
            {
                "dynamics": "userext.drifter:ROBOT",
                "scenario": "userext.ring:layout",
                "method": m,
                "robots": 4,
                "seed": s,
                "duration": 1.0,
            },
        )
        for m in ("critic", "userext.brake:Brake")
        for s in range(2)
    ]
    rows = run_campaign(tasks, out / "campaign", workers=2, progress=False).rows  # spawn workers import userext
    print([(r["id"], r["error"] or "ok") for r in rows])
    from mj_saferl.render import render_video

    print(render_video(out / "drifter", out / "drifter" / "video.mp4", width=320, height=240, video_seconds=2.0))
