"""Both paper scenarios (Section IV): all eight figures and both videos into one folder (make paper).

    python scripts/reproduce_paper.py --out runs/paper                 # our defaults (docs/reproduction.md)
    python scripts/reproduce_paper.py --out runs/paper-values --preset paper   # the paper's own values

Figure numbers follow the paper: 1-4 single integrators (error, min distance, trajectories,
weights), 5-8 unicycles. The run directories are kept next to them (integrator/, unicycle/).
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

import mj_saferl
from mj_saferl.config import PAPER_CONTROLLER
from mj_saferl.viz.figures import FIGURE_FILES, write_figures
from mj_saferl.viz.render import RenderError, render_video


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("runs/paper"))
    ap.add_argument("--preset", choices=["default", "paper"], default="default")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-video", action="store_true")
    a = ap.parse_args()
    a.out.mkdir(parents=True, exist_ok=True)
    for k, dyn in enumerate(("integrator", "unicycle")):
        preset = f"paper-{dyn}" if a.preset == "paper" else None
        # the paper's controller (21) and learning law (23), without limits or guard (the built-in robot types'
        # default is the bounded critic-sat; the critic's default law is "extrapolated", docs/learning.md)
        cfg = mj_saferl.resolve(
            dynamics=dyn, seed=a.seed, preset=preset, stop_on_violation=False, **PAPER_CONTROLLER, learning="paper"
        )
        run = a.out / dyn
        res = mj_saferl.run_episode(cfg, out=run, overwrite=True)
        s = res.summary
        print(
            f"{dyn}: {json.dumps({k2: s[k2] for k2 in ('sim_seconds', 'min_distance', 'min_swept_distance', 'violations', 'robot_contacts', 'reached', 'final_max_error', 'wall_seconds')})}"
        )
        for j, (path, name) in enumerate(zip(write_figures(run), FIGURE_FILES)):
            target = a.out / f"fig{4 * k + j + 1}_{dyn}_{name.removeprefix('fig_')}"
            shutil.copyfile(path, target)
            print(f"  wrote {target}")
        if not a.no_video:
            try:
                v = render_video(run, a.out / f"video_{dyn}.mp4")
                print(f"  wrote {v} ({v.stat().st_size / 1e6:.2f} MB)")
            except RenderError as exc:
                print(f"  no video: {exc}")


if __name__ == "__main__":
    main()
