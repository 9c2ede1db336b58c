"""Issue 10 regressions, one section per defect (1 and 2 have their own files: test_outdir.py and
test_robot_files.py)."""
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import mj_saferl
from mj_saferl.config import ConfigError

ROOT = Path(__file__).parents[1]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


def cli(*args, cwd=None, timeout=300, **kw):
    return subprocess.run([sys.executable, "-m", "mj_saferl", *args], cwd=cwd, env=ENV, capture_output=True,
                          text=True, timeout=timeout, **kw)


def one_line(r) -> str:
    """The CLI's failure: a single stderr line, no traceback."""
    err = r.stderr.strip()
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    return err


def _no_constants(name):
    raise ValueError(f"non-standard JSON constant {name}")


def strict_load(path: Path):
    return json.loads(Path(path).read_text(), parse_constant=_no_constants)


# -- defect 6: runs that simulate nothing; strict JSON --------------------------------------------

@pytest.mark.parametrize("over", [{"duration": 1e-9}, {"duration": 1e-308}, {"duration": 0.001},
                                  {"timestep": 0.01, "control_period": 0.05, "duration": 0.04}])
def test_zero_step_runs_are_refused(over):
    with pytest.raises(ConfigError, match=r"duration: got .* expected >= control_period \(at least one control step\)"):
        mj_saferl.resolve(**over)


def test_zero_step_run_refused_by_cli_without_output(tmp_path):
    r = cli("run", "--duration", "1e-9", "--out", str(tmp_path / "x"))
    assert r.returncode == 2 and "at least one control step" in one_line(r)
    assert list(tmp_path.iterdir()) == []


def test_single_robot_summary_is_strict_json(tmp_path):
    out = tmp_path / "one"
    r = cli("run", "--robots", "1", "--duration", "0.1", "--no-figures", "--out", str(out))
    assert r.returncode == 0, r.stderr
    s = strict_load(out / "summary.json")               # raises on Infinity / NaN
    assert s["min_distance"] is None and s["min_swept_distance"] is None
    assert s["status"] == "completed" and s["steps"] == 50 and s["control_steps"] == 50
    assert "min distance none (no pair)" in r.stdout


def test_every_written_summary_is_strict_json(tmp_path):
    mj_saferl.run_episode(mj_saferl.resolve(robots=3, duration=0.2), out=tmp_path / "r")
    s = strict_load(tmp_path / "r" / "summary.json")
    assert np.isfinite(s["min_distance"]) and s["steps"] == 100
