"""Discrete-time safety in full episodes: the swept audit, SafetyViolation, the guard, speed limits,
divergence, and interrupt safety of the run directory."""

import json
import signal
import subprocess
import sys
import time

import mujoco
import numpy as np
import pytest

import mj_saferl
from mj_saferl.safety.audit import NonFiniteError, SafetyViolation
from mj_saferl.config import NO_LIMIT, ConfigError

# two integrators head-on, 6 m apart, control held for 50 ms: the learned goal controller (the critic; without a
# speed limit, vmax=NO_LIMIT) is fast enough that the pair jumps through each other between two physics samples
HEAD_ON = dict(
    method="critic",
    robots=2,
    starts=[[-3.0, 0.0], [3.0, 0.02]],
    goals=[[3.0, 0.0], [-3.0, 0.0]],
    duration=10.0,
    timestep=0.005,
    control_period=0.05,
)


def test_swept_audit_catches_pass_through_that_samples_miss():
    s = mj_saferl.run_episode(mj_saferl.resolve(**HEAD_ON, vmax=NO_LIMIT, stop_on_violation=False)).summary
    assert s["violations"] >= 1 and not s["collision_free"]
    assert s["first_violation"]["kind"] == "swept" and s["first_violation"]["pair"] == [0, 1]
    assert s["min_distance"] > 0.1  # every sampled centre distance is fine ...
    assert s["min_swept_distance"] < 0.1  # ... the segments between samples are not
    assert s["status"] == "completed"


def test_violation_stops_episode_by_default_and_is_written(tmp_path):
    out = tmp_path / "run"
    with pytest.raises(SafetyViolation, match=r"robots 0 and 1 came .* between samples") as e:
        mj_saferl.run_episode(mj_saferl.resolve(**HEAD_ON, vmax=NO_LIMIT), out=out)
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "safety_violation" and s["collision_free"] is False and s["violations"] == 1
    assert e.value.result.summary["first_violation"]["time"] == pytest.approx(e.value.time)
    assert s["sim_seconds"] < 1.0


def test_guard_keeps_fast_head_on_pair_safe():
    s = mj_saferl.run_episode(mj_saferl.resolve(**HEAD_ON, vmax=3.0, guard=True)).summary
    assert s["collision_free"] and s["violations"] == 0 and s["robot_contacts"] == 0
    assert s["min_swept_distance"] > 0.1
    assert s["reached"] == 2
    assert s["guard"]["modified"] > 0 and s["guard"]["infeasible"] == 0


def test_guard_leaves_far_apart_robots_alone():
    cfg = mj_saferl.resolve(
        robots=2,
        starts=[[-3.0, 0.0], [3.0, 3.0]],
        goals=[[-3.0, 4.0], [3.0, -1.0]],
        duration=2.0,
        vmax=10.0,
        guard=True,
        control_period=0.002,
    )
    a = mj_saferl.run_episode(cfg)
    b = mj_saferl.run_episode(mj_saferl.resolve(**{**cfg.__dict__, "guard": False}))
    assert a.summary["guard"]["modified"] == 0
    np.testing.assert_array_equal(a.log["positions"], b.log["positions"])


def test_speed_limit_is_actuator_ctrlrange(tmp_path):
    mj_saferl.run_episode(
        mj_saferl.resolve(dynamics="unicycle", robots=3, duration=0.5, vmax=1.5, turn_rate_max=2.0), out=tmp_path / "u"
    )
    m = mujoco.MjModel.from_xml_path(str(tmp_path / "u" / "model.xml"))
    for a in ("vx", "vy"):  # the world-frame servos of (v cos th, v sin th), |v| <= vmax
        np.testing.assert_allclose(m.actuator(f"robot1_{a}").ctrlrange, [-1.5, 1.5])
    np.testing.assert_allclose(m.actuator("robot1_turn").ctrlrange, [-2.0, 2.0])
    log = np.load(tmp_path / "u" / "log.npz")
    assert log["positions"].shape[1] == 3
    assert np.max(np.abs(log["controls"][:, :, 0])) <= 1.5 and np.max(np.abs(log["controls"][:, :, 1])) <= 2.0


@pytest.mark.parametrize("dyn", ["integrator", "unicycle"])
def test_speed_limit_binds_and_is_a_disc(dyn):
    kw = dict(dynamics=dyn, robots=3, duration=1.0, method="critic")
    free = mj_saferl.run_episode(mj_saferl.resolve(**kw, vmax=NO_LIMIT, turn_rate_max=NO_LIMIT)).log
    lim = mj_saferl.run_episode(mj_saferl.resolve(**kw, vmax=0.5)).log
    norm = lambda u: np.linalg.norm(u, axis=2) if dyn == "integrator" else np.abs(u[:, :, 0])  # noqa: E731
    assert np.max(norm(free["controls"])) > 0.5  # the controller asks for more ...
    assert np.max(norm(lim["controls"])) <= 0.5 * (1 + 1e-6)  # ... the log holds what the actuators got
    speed = np.linalg.norm(np.diff(lim["positions"], axis=0), axis=2) / np.diff(lim["time"])[:, None]
    assert np.max(speed) <= 0.5 * 1.001  # the speed, not each axis, is limited


@pytest.mark.parametrize(
    "kw,msg",
    [
        (dict(vmax=0.0), r"vmax: got 0.0, expected > 0"),
        (dict(vmax=-2.0, guard=True), r"vmax: got -2.0"),
        (dict(guard=True, vmax=NO_LIMIT, method="critic"), r"guard: true needs vmax"),
        (dict(turn_rate_max=1.0), r"turn_rate_max: given for dynamics 'integrator'"),
        (
            dict(vmax=5.0, guard=True, control_period=0.05, timestep=0.005),
            r"guard: this configuration cannot be made safe: step too large: .*2\*5\*\(0.05 \+ 0.005\) = 0.55 m exceeds",
        ),
    ],
)
def test_unsafe_or_bad_limits_rejected(kw, msg):
    with pytest.raises(ConfigError, match=msg):
        mj_saferl.resolve(**kw)


class _Poisoned:
    """A method that drives nowhere, then NaN for robot 1 at its 4th call (or huge commands throughout)."""

    def __init__(self, setup, huge=False):
        self.calls, self.huge = 0, huge

    def control(self, t, p, th, v, active):
        self.calls += 1
        u = np.full((len(p), 2), 1e12 if self.huge else 0.0)
        if self.calls == 4 and not self.huge:
            u[1, 0] = np.nan
        return u


def test_non_finite_and_divergence_are_errors(monkeypatch):
    from mj_saferl import methods

    monkeypatch.setitem(methods.METHODS, "poisoned", methods.MethodInfo("test", _Poisoned))
    monkeypatch.setitem(methods.METHODS, "huge", methods.MethodInfo("test", lambda s: _Poisoned(s, huge=True)))
    with pytest.raises(NonFiniteError, match=r"control of robot 1 became non-finite at t = 0.006 s"):
        mj_saferl.run_episode(mj_saferl.resolve(robots=3, duration=0.5, method="poisoned", vmax=NO_LIMIT))
    with pytest.raises(NonFiniteError, match=r"MuJoCo reported an unstable simulation"):
        mj_saferl.run_episode(mj_saferl.resolve(robots=3, duration=0.5, method="huge", vmax=NO_LIMIT))  # (no clip)
    # inside the compiled loop: a learning rate that overflows the weights in the first Euler step
    with pytest.raises(NonFiniteError, match=r"(control|weights) of robot \d+ became non-finite at t = 0 s"):
        mj_saferl.run_episode(
            mj_saferl.resolve(
                robots=3, duration=0.5, alpha=1.7e308, weight_init_std=1.0, method="critic", vmax=NO_LIMIT
            )
        )


def _cli(*args):
    return [sys.executable, "-m", "mj_saferl", "run", *args]


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL])
def test_interrupted_run_leaves_no_claiming_summary(tmp_path, sig):
    # 3000 s simulated: 1.5 million physics steps, ~15 s of loop on an idle machine, so the signal lands mid-run even when the machine is loaded
    out = tmp_path / "long"
    # a shell that starts us in the background leaves SIGINT ignored, and Python keeps it so: restore the
    # default disposition in the child, as an interactive terminal would have it
    p = subprocess.Popen(
        _cli("--robots", "10", "--duration", "3000", "--no-progress", "--out", str(out)),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    try:
        deadline = time.time() + 60
        while time.time() < deadline and not list(tmp_path.glob(".long.incomplete-*")):
            time.sleep(0.05)
        time.sleep(1.0)
        p.send_signal(sig)
        p.wait(timeout=60)
    finally:
        p.kill()
        p.communicate()
    assert not out.exists()  # never a run directory that claims success
    leftovers = list(tmp_path.glob(".long.incomplete-*"))
    if sig == signal.SIGINT:
        assert leftovers == []  # cleaned up
    else:
        assert len(leftovers) == 1  # killed: only a clearly marked incomplete directory
        assert not (leftovers[0] / "summary.json").exists()


def test_campaign_slice_guard_cells_are_safe(tmp_path):
    """A fast slice of scripts/campaign.py: 20 guarded episodes per dynamics, close start pairs and
    adversarial layouts included; every one violation-free (the full campaign is `make campaign`)."""
    sys.path.insert(0, str(__import__("pathlib").Path(__file__).parents[1] / "scripts"))
    import campaign as script
    from mj_saferl.experiments.campaign import Task, run_campaign

    picked = []
    for dyn in ("integrator", "unicycle"):
        cell = [t for t in script.tasks() if t.cell == f"{dyn}-N10-guard"]
        chosen = [t for t in cell if "/paper/" in t.id][:11] + [t for t in cell if "/paper/" not in t.id][::17][:9]
        picked += [Task(t.id, t.cell, {**t.config, "duration": 5.0}) for t in chosen]
    assert len(picked) == 40 and any(t.config.get("close_start") == pytest.approx(0.105) for t in picked)
    res = run_campaign(picked, tmp_path / "slice", workers=2, progress=False)
    assert len(res.rows) == 40
    for row in res.rows:
        assert row["error"] == "", row
        assert row["violations"] == 0 and row["robot_contacts"] == 0 and row["collision_free"] is True, row
        assert row["mujoco_warnings"] == 0
