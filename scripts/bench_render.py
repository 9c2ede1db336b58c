"""Rendered + encoded frames per second of render_video for a 10-robot run, at 640x480 and 1280x720.

    .venv/bin/python scripts/bench_render.py [--run RUN_DIR] [--frames 150] [--repeats 3]

Without --run, a 10-robot integrator episode (5 s) is simulated into a temporary directory first.
Timing covers the whole render_video call minus its one-off setup (GL context, scene build), i.e. the
frame loop and the encoder finishing the file; the median over repeats is printed.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import mj_saferl
from mj_saferl.config import PAPER_CONTROLLER
from mj_saferl.viz.render import ReplayRenderer, gl_backend, render_video


def bench(run: Path, width: int, height: int, frames: int, repeats: int, out_dir: Path, **kw) -> list[float]:
    # setup cost alone, to subtract: open and close a renderer
    t = time.perf_counter()
    ReplayRenderer(run, width, height, **kw).close()
    setup = time.perf_counter() - t
    rates = []
    for k in range(repeats):
        out = out_dir / f"bench_{width}x{height}_{k}.mp4"
        t = time.perf_counter()
        render_video(run, out, width=width, height=height, fps=30, video_seconds=frames / 30, progress=False, **kw)
        dt = time.perf_counter() - t - setup
        rates.append(frames / dt)
    return rates


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", type=Path, help="run directory to render (default: simulate a 10-robot episode)")
    ap.add_argument("--frames", type=int, default=150)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--antialias", action="store_true", help="also time with 4x multisampling")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        run = args.run
        if run is None:
            run = tmp / "run"
            mj_saferl.run_episode(
                mj_saferl.resolve(dynamics="integrator", robots=10, duration=5, **PAPER_CONTROLLER), out=run
            )
        print(f"backend: {gl_backend()}; {args.frames} frames x {args.repeats} repeats, run {run}")
        configs = [dict(antialias=False)] + ([dict(antialias=True)] if args.antialias else [])
        for kw in configs:
            for w, h in ((640, 480), (1280, 720)):
                rates = bench(run, w, h, args.frames, args.repeats, tmp, **kw)
                print(
                    f"{w}x{h} antialias={kw['antialias']}: median {statistics.median(rates):.1f} frames/s "
                    f"rendered+encoded (runs: {', '.join(f'{r:.1f}' for r in rates)})"
                )


if __name__ == "__main__":
    main()
