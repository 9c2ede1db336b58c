"""Full MuJoCo episodes: outputs, determinism, contact-free runs and goal reaching for both dynamics."""

import json
import subprocess
import sys

import numpy as np
import pytest

import mj_saferl
from mj_saferl.config import ConfigError

KEYS = [
    "dynamics",
    "robots",
    "seed",
    "sim_seconds",
    "steps",
    "safety_distance",
    "detection_radius",
    "min_distance",
    "robot_contacts",
    "collision_free",
    "reached",
    "final_max_error",
    "wall_seconds",
    "startup_seconds",
    "mujoco_warnings",
]


def test_run_directory_contents_and_replay(tmp_path):
    cfg = mj_saferl.resolve(dynamics="unicycle", robots=4, duration=2.0, goal_circle_radius=3.0, start_box=2.0)
    out = tmp_path / "run"
    res = mj_saferl.run_episode(cfg, out=out)
    s = json.loads((out / "summary.json").read_text())
    assert set(KEYS) <= set(s)
    log = np.load(out / "log.npz")
    T = len(log["time"])
    assert log["positions"].shape == (T, 4, 2) and log["headings"].shape == (T, 4)
    assert log["weights"].shape == (T, 4, 10) and log["controls"].shape == (T, 4, 2)
    for k in ("min_distance", "max_error"):
        assert log[k].shape == (T,)
    assert log["active"].shape == (T, 4) and log["active"].dtype == bool
    import mujoco

    mujoco.MjModel.from_xml_path(str(out / "model.xml"))  # reopens in MuJoCo
    # the resolved config repeats the run exactly
    again = mj_saferl.run_episode(mj_saferl.resolve(file=out / "config.toml"), out=tmp_path / "again")
    log2 = np.load(tmp_path / "again" / "log.npz")
    for k in log.files:
        np.testing.assert_array_equal(log[k], log2[k])
    assert res.summary["min_distance"] == again.summary["min_distance"]
    assert not list(tmp_path.glob(".*incomplete*"))


def test_integrator_has_no_heading_log(tmp_path):
    res = mj_saferl.run_episode(mj_saferl.resolve(robots=3, duration=0.2), out=tmp_path / "r")
    assert "headings" not in np.load(tmp_path / "r" / "log.npz").files
    assert res.log["weights"].shape[2] == 3


def test_existing_nonempty_out_is_refused(tmp_path):
    out = tmp_path / "busy"
    out.mkdir()
    (out / "keep.txt").write_text("x")
    with pytest.raises(ConfigError, match="exists and is not empty"):
        mj_saferl.run_episode(mj_saferl.resolve(robots=2, duration=0.1), out=out)
    assert (out / "keep.txt").exists() and len(list(out.iterdir())) == 1
    # --overwrite replaces only a run directory mj-saferl wrote (tests/test_outdir.py): a foreign one is kept
    with pytest.raises(ConfigError, match="no .mj_saferl-run marker"):
        mj_saferl.run_episode(mj_saferl.resolve(robots=2, duration=0.1), out=out, overwrite=True)
    assert (out / "keep.txt").exists() and len(list(out.iterdir())) == 1


@pytest.mark.parametrize("seed", [0, 1])
def test_default_integrator_episode_is_collision_free_and_reaches(seed):
    s = mj_saferl.run_episode(mj_saferl.resolve(dynamics="integrator", seed=seed)).summary
    assert s["robot_contacts"] == 0 and s["min_distance"] > s["safety_distance"] and s["collision_free"]
    assert s["reached"] == 10, s
    assert sum(s["mujoco_warnings"].values()) == 0


@pytest.mark.parametrize("seed", [0, 1])
def test_default_unicycle_episode_is_collision_free_and_reaches(seed):
    s = mj_saferl.run_episode(mj_saferl.resolve(dynamics="unicycle", seed=seed)).summary
    assert s["robot_contacts"] == 0 and s["min_distance"] > s["safety_distance"] and s["collision_free"]
    assert s["reached"] == 10, s
    assert all(t is not None for t in s["arrival_times"])
    assert sum(s["mujoco_warnings"].values()) == 0


def test_cli_run_and_module_entry(tmp_path):
    out = tmp_path / "cli"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "mj_saferl",
            "run",
            "--dynamics",
            "integrator",
            "--robots",
            "3",
            "--seed",
            "2",
            "--duration",
            "0.5",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr
    assert (out / "summary.json").exists() and "reached" in r.stdout
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "mj_saferl",
            "run",
            "--robots",
            "3",
            "--set",
            "safety_distance=-1",
            "--out",
            str(tmp_path / "bad"),
        ],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2 and r.stderr.strip().count("\n") == 0
    assert "safety_distance: got -1.0, expected > 0" in r.stderr
    assert not (tmp_path / "bad").exists()
