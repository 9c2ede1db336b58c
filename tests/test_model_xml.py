"""model.xml is the episode: the start as keyframe (and qpos0), goals as contact-free sites, the video's colours."""

import mujoco
import numpy as np
import pytest

from mj_saferl.config import resolve
from mj_saferl.experiments.episode import run_episode
from mj_saferl.sim import START_KEY
from mj_saferl.viz.render import robot_colors


@pytest.mark.parametrize("dynamics", ["integrator", "unicycle"])
def test_model_xml_holds_the_start_goals_and_colours(tmp_path, dynamics):
    res = run_episode(resolve(dynamics=dynamics, robots=10, duration=0.2), out=tmp_path / "run")
    m = mujoco.MjModel.from_xml_path(str(tmp_path / "run" / "model.xml"))
    d = mujoco.MjData(m)
    n = res.config.robots
    qx = [m.jnt_qposadr[m.joint(f"robot{i}_x").id] for i in range(n)]
    qy = [m.jnt_qposadr[m.joint(f"robot{i}_y").id] for i in range(n)]
    start = res.log["positions"][0]
    for reset in ("keyframe", "qpos0"):  # the keyframe, and what a viewer shows on open (mj_resetData)
        if reset == "keyframe":
            mujoco.mj_resetDataKeyframe(m, d, m.key(START_KEY).id)
        else:
            mujoco.mj_resetData(m, d)
        mujoco.mj_forward(m, d)
        assert np.array_equal(d.qpos[qx], start[:, 0]) and np.array_equal(d.qpos[qy], start[:, 1])
        xy = np.array([d.xpos[m.body(f"robot{i}_base").id][:2] for i in range(n)])
        assert np.allclose(xy, start, atol=1e-12)
        if dynamics == "unicycle" and reset == "keyframe":  # (qpos0 has heading 0: a turned body turns its slides)
            qth = [m.jnt_qposadr[m.joint(f"robot{i}_yaw").id] for i in range(n)]
            assert np.array_equal(d.qpos[qth], res.log["headings"][0])
        assert d.ncon == 0  # the start is contact-free
    # goals: one visual site per robot at its goal, in its colour, taking part in no contact
    from mj_saferl.scenarios import make_episode

    goals = make_episode(res.config, res.log["weights"].shape[2]).goals
    colors = robot_colors(n)
    for i in range(n):
        s = m.site(f"robot{i}_goal")
        assert np.allclose(d.site_xpos[s.id][:2], goals[i])
        assert np.allclose(m.site_rgba[s.id][:3], colors[i], atol=1e-3)
        assert np.allclose(m.geom_rgba[m.geom(f"robot{i}_hull").id][:3], colors[i], atol=1e-3)
    # a second of stepping from the start with no commands: still no contact, no warning
    mujoco.mj_resetDataKeyframe(m, d, m.key(START_KEY).id)
    for _ in range(500):
        mujoco.mj_step(m, d)
        assert d.ncon == 0
    assert not any(w.number for w in d.warning)
