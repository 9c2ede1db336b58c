"""The video ends shortly after the robots stop moving, and its last frame shows the whole paths."""

import numpy as np
import pytest

from mj_saferl.viz import render
from mj_saferl.viz.render import QUIET_TAIL_S, frame_times, quiet_end


def test_quiet_end_cuts_the_still_part():
    t = np.linspace(0, 20, 2001)
    x = np.minimum(t, 6.0)  # moves for 6 s, then stands still
    pos = np.stack([np.stack([x, 0 * x], 1), np.stack([-x, 0 * x], 1)], axis=1)  # (T, 2, 2)
    end = quiet_end(t, pos)
    assert end == pytest.approx(6.0 + QUIET_TAIL_S, abs=0.02)
    ft = frame_times(t, 30, None, end)
    assert ft[-1] == pytest.approx(end) and len(ft) == round(end * 30)  # real time up to the end of motion
    still = quiet_end(t, np.zeros((len(t), 2, 2)))
    assert still == t[-1]  # nothing moves: the whole log
    moving = quiet_end(t, np.stack([np.stack([t, 0 * t], 1)], axis=1))
    assert moving == t[-1]  # always moving: the whole log


def test_last_frame_has_the_full_trail(tmp_path):
    try:
        render.gl_backend()
    except render.RenderError as exc:
        pytest.skip(f"no OpenGL backend works here: {exc}")
    from mj_saferl.config import resolve
    from mj_saferl.experiments.episode import run_episode

    res = run_episode(resolve(robots=3, duration=4.0), out=tmp_path / "r")
    with render.ReplayRenderer(res, 320, 240, trail_seconds=0.2) as rr:
        t = float(res.log["time"][-1])
        fading, full = rr.render(t), rr.render(t, full_trail=True)
    floor = np.all(np.abs(fading.astype(int) - full.astype(int)) <= 2, axis=2)
    assert (~floor).sum() > 200  # the whole paths add many pixels the short trail does not have


def test_robot_ids_are_drawn(tmp_path, monkeypatch):
    try:
        render.gl_backend()
    except render.RenderError as exc:
        pytest.skip(f"no OpenGL backend works here: {exc}")
    from mj_saferl.config import resolve
    from mj_saferl.experiments.episode import run_episode

    res = run_episode(resolve(robots=3, duration=1.0))
    with render.ReplayRenderer(res, 320, 240) as rr:
        labelled = rr.render(0.5)
        monkeypatch.setattr(render, "MAX_ID_LABELS", 0)
        bare = rr.render(0.5)
    assert np.count_nonzero(np.any(labelled != bare, axis=2)) > 20  # three digits' worth of pixels
