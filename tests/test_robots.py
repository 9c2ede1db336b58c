"""Robot types as registered units: the generic path (any f, g) against the kernel's fast paths and the
NumPy reference of (22)/(23), and a robot type written outside the package (an integrator in a constant
current, f = c, g = I) through run_episode, a spawn campaign and render."""

import dataclasses
import os
import textwrap

import numpy as np
import pytest

import mj_saferl
from mj_saferl.config import ConfigError
from mj_saferl.core.basis import QuadraticBasis
from mj_saferl.core.critic import CriticParams, critic_terms
from mj_saferl.core.dynamics import INTEGRATOR, UNICYCLE, Dynamics
from mj_saferl.robots import ROBOTS, RobotType, get_robot, register_robot


def test_registry_holds_every_fact_of_the_built_ins():
    for name, rt in ROBOTS.items():
        assert rt.path.is_file() and rt.basis_size == QuadraticBasis(rt.dynamics.n).eta
        assert get_robot(name) is rt
    assert ROBOTS["unicycle"].defaults["F"] == 0.1 and mj_saferl.resolve(dynamics="unicycle").F == 0.1
    with pytest.raises(ConfigError, match=r"dynamics: got 'unicycel' \(did you mean 'unicycle'\?\)"):
        mj_saferl.resolve(dynamics="unicycel")


def _drift(c):
    c = np.asarray(c, dtype=float)
    return Dynamics("drift", 2, 2, ("v_x", "v_y"), lambda z: np.broadcast_to(c, z.shape).copy(), INTEGRATOR.g)


def test_generic_terms_with_drift_match_the_papers_22_23(rng):
    # integrator in a current f = c: e = ||z~||^2 + dV^T c - 1/4 ||dV||^2, sigma = dphi (c - dV / 2)   (22), (23)
    b, c = QuadraticBasis(2), np.array([0.3, -0.2])
    z = rng.normal(size=(5, 2))
    W = rng.normal(size=(5, 3))
    dV = np.column_stack([2 * W[:, 0] * z[:, 0] + W[:, 1] * z[:, 1], W[:, 1] * z[:, 0] + 2 * W[:, 2] * z[:, 1]])
    e = (z**2).sum(1) + dV @ c - 0.25 * (dV**2).sum(1)
    v = c - 0.5 * dV
    sigma = np.column_stack([2 * z[:, 0] * v[:, 0], z[:, 0] * v[:, 1] + z[:, 1] * v[:, 0], 2 * z[:, 1] * v[:, 1]])
    m = 1 + (sigma**2).sum(1)
    t = critic_terms(b, CriticParams(alpha=2.0, F=0.1, stabiliser=False, learning="paper"), _drift(c), z, z, W)
    np.testing.assert_allclose(t.e, e, rtol=1e-12)
    np.testing.assert_allclose(t.sigma, sigma, rtol=1e-12)
    np.testing.assert_allclose(t.W_dot, -2.0 * sigma * (e / m**2)[:, None] - 2.0 * 0.1 * W, rtol=1e-12)
    still = critic_terms(b, CriticParams(stabiliser=False), INTEGRATOR, z, z, W).e  # the kernel's f = 0
    assert np.max(np.abs(still - e)) > 1e-3  # f reaches the residual


@pytest.mark.parametrize("dyn", [INTEGRATOR, UNICYCLE], ids=lambda d: d.name)
def test_generic_terms_equal_the_kernels_for_f_zero(dyn, rng):
    b = QuadraticBasis(dyn.n)
    z = dyn.state(rng.normal(size=(6, 2)), rng.uniform(-3, 3, 6) if dyn.n == 4 else None)
    zt = z - dyn.state(rng.normal(size=(6, 2)), rng.uniform(-3, 3, 6) if dyn.n == 4 else None)
    W = rng.normal(size=(6, b.eta))
    u = rng.normal(size=(6, 2))
    p = CriticParams(alpha=1.5, F=0.2, stabiliser=True, stabiliser_margin=0.3, learning="paper")
    same = dataclasses.replace(dyn, name=dyn.name + "-generic")  # equal f, g, but not the built-in object
    for us in (None, u):
        k, g = critic_terms(b, p, dyn, z, zt, W, us), critic_terms(b, p, same, z, zt, W, us)
        for f in ("e", "sigma", "m", "upsilon", "W_dot"):
            np.testing.assert_allclose(getattr(g, f), getattr(k, f), rtol=1e-10, atol=1e-12, err_msg=f)


@pytest.mark.parametrize("name", ["integrator", "unicycle"])
def test_a_generic_robot_type_runs_the_episode_of_the_fast_path(name, tmp_path):
    # the same model through kernel_model "generic" (NumPy, once per control period): the same episode
    rt = ROBOTS[name]
    twin = register_robot(
        dataclasses.replace(
            rt,
            name=f"{name}-generic-twin",
            kernel_model="generic",
            dynamics=dataclasses.replace(rt.dynamics, name=f"{name}-twin"),
        )
    )
    try:
        # generic: the critic with (23) only (the twin copies the defaults, critic-sat among them)
        kw = dict(robots=4, duration=1.0, seed=2, weight_init_std=0.1, vmax=1.0, learning="paper", method="critic")
        a = mj_saferl.run_episode(mj_saferl.resolve(dynamics=name, **kw))
        b = mj_saferl.run_episode(mj_saferl.resolve(dynamics=twin.name, **kw))
    finally:
        del ROBOTS[twin.name]
    np.testing.assert_allclose(b.log["positions"], a.log["positions"], atol=1e-7)
    np.testing.assert_allclose(b.log["weights"], a.log["weights"], atol=1e-5)
    assert b.summary["steps"] == a.summary["steps"]


DRIFTER = '''
"""A user's robot type: a single integrator in a constant current, z' = c + u (f = c, g = I)."""
from pathlib import Path

import numpy as np

from mj_saferl.core.dynamics import Dynamics
from mj_saferl.robots import RobotType

CURRENT = np.array([0.2, -0.1])   # m/s


def f(z):
    return np.broadcast_to(CURRENT, z.shape).copy()


def g(z):
    return np.broadcast_to(np.eye(2), (len(z), 2, 2))


ROBOT = RobotType(name="drifter", dynamics=Dynamics("drifter", 2, 2, ("v_x", "v_y"), f, g),
                  file=str(Path(__file__).with_name("drifter.xml")), joints=("x", "y"), actuators=("vx", "vy"),
                  defaults={"alpha": 5.0}, render={"heading_marker": False})
'''

BRAKE = '''
import numpy as np

class Brake:
    def __init__(self, setup):
        self.n = len(setup.goals)

    def control(self, t, positions, headings, velocities, active):
        return np.zeros((self.n, 2))
'''


@pytest.fixture
def user_robot(tmp_path, monkeypatch):
    from mj_saferl.robots import MODELS_DIR

    pkg = tmp_path / "userbot"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "drifter.py").write_text(textwrap.dedent(DRIFTER))
    (pkg / "brake.py").write_text(textwrap.dedent(BRAKE))
    (pkg / "drifter.xml").write_text((MODELS_DIR / "integrator.xml").read_text())  # the user's own MJCF file
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")]))
    return tmp_path


def test_robot_type_from_outside_the_package(user_robot, tmp_path):
    from mj_saferl.experiments.campaign import run_campaign
    from mj_saferl.viz.render import render_video

    cfg = mj_saferl.resolve(dynamics="userbot.drifter:ROBOT", robots=3, duration=1.0, seed=1)
    assert cfg.alpha == 5.0  # the type's own defaults
    res = mj_saferl.run_episode(cfg, out=tmp_path / "run")
    assert res.summary["dynamics"] == "userbot.drifter:ROBOT" and res.summary["mujoco_warnings"]["BADQACC"] == 0
    # f = c really moves the robots: with u = 0 they drift with the current
    still = mj_saferl.run_episode(
        mj_saferl.resolve(
            dynamics="userbot.drifter:ROBOT", method="userbot.brake:Brake", robots=3, duration=1.0, seed=1
        )
    )
    moved = still.log["positions"][-1] - still.log["positions"][0]
    np.testing.assert_allclose(moved, np.tile([0.2, -0.1], (3, 1)) * still.log["time"][-1], atol=2e-3)
    # a spawn campaign imports it by path in every worker
    tasks = [
        {"id": f"s{s}", "cell": "d", "robots": 3, "seed": s, "duration": 0.3, "dynamics": "userbot.drifter:ROBOT"}
        for s in range(2)
    ]
    camp = run_campaign(tasks, tmp_path / "camp", workers=2, progress=False)
    assert [r["error"] for r in camp.rows] == ["", ""]
    try:
        video = render_video(
            tmp_path / "run", tmp_path / "v.mp4", width=160, height=120, fps=10, video_seconds=0.5, progress=False
        )
    except mj_saferl.viz.render.RenderError as exc:  # no offscreen GL here: the one thing not shown
        pytest.skip(f"no offscreen rendering: {exc}")
    assert video.stat().st_size > 1000


def test_a_robot_type_the_guard_does_not_support_is_refused(user_robot):
    with pytest.raises(ConfigError, match=r"guard: true with dynamics 'userbot.drifter:ROBOT', which the guard"):
        mj_saferl.resolve(dynamics="userbot.drifter:ROBOT", guard=True, vmax=1.0)


def test_a_robot_type_is_checked_when_declared():
    with pytest.raises(ValueError, match="kernel_model"):
        RobotType("x", INTEGRATOR, "integrator.xml", ("x", "y"), ("vx", "vy"), kernel_model="fast")
    with pytest.raises(ValueError, match="joints"):
        RobotType("x", UNICYCLE, "unicycle.xml", ("x", "y"), ("vx", "vy"))
