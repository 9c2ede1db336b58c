"""mj-saferl view / run --view: what can be checked without a display."""

import numpy as np
import pytest

from mj_saferl import cli
from mj_saferl.config import resolve
from mj_saferl.experiments.episode import run_episode
from mj_saferl.viz import viewer


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("view") / "uni"
    run_episode(resolve(dynamics="unicycle", robots=4, duration=0.5), out=d)
    return d


def test_replay_state_sequence_equals_the_log(run_dir):
    rep = viewer.Replay(run_dir)
    with np.load(run_dir / "log.npz") as z:
        pos, th = z["positions"], z["headings"]
    m, d = rep.model, rep.data
    hull = [m.geom(f"robot{i}_hull").id for i in range(rep.n)]
    body = [m.body(f"robot{i}_base").id for i in range(rep.n)]
    for k in range(len(rep.times)):
        rep.show(k)
        assert np.allclose(d.geom_xpos[hull, :2], pos[k], atol=1e-12)  # world positions, not just qpos
        yaw = np.arctan2(d.xmat[body, 3], d.xmat[body, 0])
        assert np.allclose(np.angle(np.exp(1j * (yaw - th[k]))), 0, atol=1e-9)
    assert rep.index_at(rep.times[-1] + 1) == len(rep.times) - 1 and rep.index_at(-1) == 0


def test_view_refuses_cleanly_without_display(run_dir, monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(viewer.sys, "platform", "linux")
    assert cli.main(["view", str(run_dir)]) == 6  # EXIT_CODES: the environment (no display)
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no display" in err[0] and "Traceback" not in err[0]
    # run --view refuses before anything runs (no run directory appears)
    out = run_dir.parent / "never"
    assert cli.main(["run", "--robots", "2", "--duration", "0.1", "--view", "--out", str(out)]) == 6
    assert "no display" in capsys.readouterr().err and not out.exists()


def test_headless_gl_is_named(monkeypatch):
    monkeypatch.setenv("DISPLAY", ":0")
    monkeypatch.setenv("MUJOCO_GL", "egl")
    assert "MUJOCO_GL=egl" in viewer.display_problem()


def test_live_hook_sees_every_frame():
    seen = []
    res = run_episode(resolve(robots=3, duration=0.2), live=lambda sim, t: seen.append(t))
    assert len(seen) >= 6 and seen == sorted(seen) and seen[-1] == pytest.approx(res.summary["sim_seconds"])
