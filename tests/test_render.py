"""Offscreen MP4s of recorded runs: decodable, not blank, reproducible, and a clear error without GL."""

import os
import subprocess
import sys

import numpy as np
import pytest

import mj_saferl
from mj_saferl.viz import render
from mj_saferl.viz.render import RenderError, ReplayRenderer, frame_times, render_video, robot_colors


def _gl_or_skip():
    try:
        return render.gl_backend()
    except RenderError as exc:
        pytest.skip(f"no OpenGL backend works here: {exc}")


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "int"
    mj_saferl.run_episode(
        mj_saferl.resolve(dynamics="integrator", robots=6, duration=1.5, alpha=10, stabiliser_margin=0.25), out=out
    )
    return out


@pytest.fixture(scope="module")
def unicycle_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "uni"
    mj_saferl.run_episode(mj_saferl.resolve(dynamics="unicycle", robots=4, duration=20, goal_radius=1.5), out=out)
    return out


def test_palette_distinct_and_stable():
    c = robot_colors(10)
    assert c.shape == (10, 3) and np.all((c >= 0) & (c <= 1))
    assert len({tuple(np.round(x, 3)) for x in c}) == 10
    big = robot_colors(40)
    assert big.shape == (40, 3) and len({tuple(np.round(x, 3)) for x in big}) == 40
    np.testing.assert_array_equal(robot_colors(10), c)


def test_frame_times_timelapse():
    t = np.linspace(0, 300, 3001)
    ft = frame_times(t, fps=30, video_seconds=None)  # long run: 20 s time-lapse
    assert len(ft) == 600 and ft[0] == 0 and ft[-1] == 300
    assert len(frame_times(t[:31], fps=10, video_seconds=2)) == 20


def test_mp4_decodes_with_expected_frames(run_dir, tmp_path):
    _gl_or_skip()
    import imageio.v2 as imageio

    out = render_video(run_dir, tmp_path / "v.mp4", width=320, height=240, fps=10, video_seconds=1.2, progress=False)
    assert out.is_file() and out.stat().st_size > 1000
    frames = imageio.mimread(out, memtest=False)
    assert len(frames) == 12
    assert frames[0].shape == (240, 320, 3)


def test_frames_show_robots_and_goals(run_dir):
    _gl_or_skip()
    with ReplayRenderer(run_dir, 480, 360) as rr:
        img = rr.render(rr.run.time[-1] / 2).astype(int)
    assert img.shape == (360, 480, 3) and img.std() > 10
    # every robot's colour (hull and goal diamond are drawn in it, flat-lit from above) is on screen
    found = 0
    for c in (robot_colors(rr.run.n) * 255).astype(int):
        found += np.count_nonzero(np.abs(img - c).max(axis=2) <= 12) >= 40
    assert found == rr.run.n


def test_unicycle_frame_and_arrivals(unicycle_dir):
    _gl_or_skip()
    with ReplayRenderer(unicycle_dir, 320, 240, show_detection=True) as rr:
        first = rr.render(rr.run.time[0])
        last = rr.render(rr.run.time[-1])
    assert first.std() > 10 and not np.array_equal(first, last)


def test_same_log_same_frames(run_dir, tmp_path):
    _gl_or_skip()
    import imageio.v2 as imageio

    times = np.linspace(0, 1.5, 4)
    with ReplayRenderer(run_dir, 320, 240) as a:
        fa = [a.render(t) for t in times]
    with ReplayRenderer(run_dir, 320, 240) as b:
        fb = [b.render(t) for t in times]
    for x, y in zip(fa, fb):
        np.testing.assert_array_equal(x, y)
    v1 = render_video(run_dir, tmp_path / "a.mp4", width=320, height=240, fps=10, video_seconds=0.5, progress=False)
    v2 = render_video(run_dir, tmp_path / "b.mp4", width=320, height=240, fps=10, video_seconds=0.5, progress=False)
    for x, y in zip(imageio.mimread(v1), imageio.mimread(v2)):
        np.testing.assert_array_equal(x, y)


def test_odd_size_rejected(run_dir):
    with pytest.raises(ValueError, match="even"):
        ReplayRenderer(run_dir, 321, 240)


def test_no_backend_clear_message(monkeypatch):
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    monkeypatch.setattr(render, "_probe", lambda backend: (False, f"cannot load lib for {backend}"))
    monkeypatch.delitem(sys.modules, "OpenGL", raising=False)
    render.gl_backend.cache_clear()
    try:
        with pytest.raises(RenderError) as info:
            render.gl_backend()
    finally:
        render.gl_backend.cache_clear()
    msg = str(info.value)
    assert "neither EGL nor OSMesa" in msg and "libegl1" in msg and "libosmesa6" in msg
    assert "egl: cannot load lib for egl" in msg


def test_invalid_mujoco_gl_in_subprocess(run_dir, tmp_path):
    code = (
        "import sys\nfrom mj_saferl.render import render_video, RenderError\n"
        "try:\n    render_video(sys.argv[1], sys.argv[2], width=64, height=64, progress=False)\n"
        "except RenderError as e:\n    print('RenderError:', e)\n    sys.exit(3)\n"
    )
    env = dict(os.environ, MUJOCO_GL="bogus")
    p = subprocess.run(
        [sys.executable, "-c", code, str(run_dir), str(tmp_path / "x.mp4")],
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert p.returncode == 3, p.stderr
    assert "MUJOCO_GL='bogus'" in p.stdout and "'egl' or 'osmesa'" in p.stdout
    assert not (tmp_path / "x.mp4").exists()


def test_hud_text_on_a_dark_panel(run_dir):
    """The HUD's labels stand out: the panel under the top-left block is dark (MuJoCo's translucent box alone
    left it mid-grey on the light floor), its labels and values bright."""
    _gl_or_skip()
    with ReplayRenderer(run_dir, 960, 540) as rr:
        img = rr.render(rr.run.time[-1] / 2).astype(float).mean(axis=2)
    floor = np.median(img[200:340, 380:580][img[200:340, 380:580] > 200])  # the checker floor, centre of frame
    labels, values = img[5:90, 5:150], img[5:90, 170:240]
    assert np.median(labels) < 0.3 * floor  # the panel, not the floor
    assert labels.max() > 200 and values.max() > 240
