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


# -- defect 3: one writer per campaign / comparison directory --------------------------------------

def _campaign_argv(out, seeds=40, duration="0.2"):
    return ["campaign", "--robots", "3", "--seeds", str(seeds), "--duration", duration, "--workers", "1",
            "--no-progress", "--out", str(out)]


def _wait_for(pred, timeout=120.0, what="condition"):
    import time

    end = time.time() + timeout
    while time.time() < end:
        if pred():
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def test_second_campaign_on_the_same_directory_is_refused(tmp_path):
    import signal

    from mj_saferl.experiments.campaign import LOCK, read_results

    out = tmp_path / "camp"
    first = subprocess.Popen([sys.executable, "-m", "mj_saferl", *_campaign_argv(out, seeds=1000)], env=ENV,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        _wait_for(lambda: (out / "results.csv").exists() and (out / "results.csv").stat().st_size > 300,
                  what="the first campaign's rows")
        second = cli(*_campaign_argv(out, seeds=1000))
        assert second.returncode == 2
        err = one_line(second)
        assert f"is being written by another mj-saferl process (pid {first.pid})" in err, err
        assert first.poll() is None, "the first campaign ended before the second was tried"
        first.send_signal(signal.SIGTERM)          # stops like Ctrl-C, keeping its rows
        first.communicate(timeout=120)
    finally:
        first.kill()
    rows = read_results(out)
    text = (out / "results.csv").read_text()
    lines = text.splitlines()
    assert text.endswith("\n") and len(lines) == len(rows) + 1 and len(rows) >= 2    # none torn, none repeated
    assert len({r["id"] for r in rows}) == len(rows) and all(not r["error"] for r in rows)
    # the lock went with the process: resuming works
    again = cli(*_campaign_argv(out, seeds=2))
    assert again.returncode == 0 and "0 episodes run, 2 already done" in again.stdout, again.stderr
    assert (out / LOCK).exists()


def test_lock_is_exclusive_across_processes_and_reentrant_within_one(tmp_path):
    from mj_saferl.experiments.campaign import DirectoryLocked, lock_dir

    holder = subprocess.Popen([sys.executable, "-c", "import sys, time; from mj_saferl.experiments.campaign import "
                               "lock_dir\nwith lock_dir(sys.argv[1]):\n    print('held', flush=True); time.sleep(60)",
                               str(tmp_path)], env=ENV, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(DirectoryLocked, match=f"pid {holder.pid}"):
            with lock_dir(tmp_path):
                pass
    finally:
        holder.kill()
        holder.wait()
    with lock_dir(tmp_path):          # freed by the kill
        with lock_dir(tmp_path):      # re-entrant in one process (compare -> campaign)
            pass


def test_campaign_refuses_a_foreign_directory_and_a_foreign_results_csv(tmp_path):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "summary.json").write_text('{"mine": true}')
    r = cli(*_campaign_argv(mine, seeds=1))
    assert r.returncode == 2 and "is not empty and has no results.csv" in one_line(r)
    assert (mine / "summary.json").read_text() == '{"mine": true}'
    for content in (b"a,b,c\n1,2,3\n", b"\xff\xfe\x00b\x00i\x00n"):
        d = tmp_path / f"foreign{len(content)}"
        d.mkdir()
        (d / "results.csv").write_bytes(content)
        r = cli(*_campaign_argv(d, seeds=1))
        assert r.returncode == 2, r.stderr
        assert "results.csv" in one_line(r) and (d / "results.csv").read_bytes() == content


# -- defect 5: workers die with their parent -----------------------------------------------------

def _session_members(sid: int) -> list[int]:
    out = []
    for p in Path("/proc").iterdir():
        if not p.name.isdigit():
            continue
        try:
            stat = (p / "stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2:].split()
        if fields[0] != "Z" and int(fields[3]) == sid:   # state, ppid, pgrp, session
            out.append(int(p.name))
    return out


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_sigkilled_campaign_leaves_no_survivors(tmp_path):
    import signal
    import time

    out = tmp_path / "camp"
    argv = _campaign_argv(out, seeds=200, duration="5")
    argv[argv.index("--workers") + 1] = "2"
    p = subprocess.Popen([sys.executable, "-m", "mj_saferl", *argv], env=ENV, stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        # the workers are up when they have started an episode: wait for them (>= 3 processes: parent, 2 workers)
        _wait_for(lambda: len(_session_members(p.pid)) >= 3, what="the workers")
        time.sleep(3.0)
        assert len(_session_members(p.pid)) >= 3
        os.kill(p.pid, signal.SIGKILL)
        p.wait(timeout=30)
        end = time.time() + 20
        while time.time() < end and _session_members(p.pid):
            time.sleep(0.2)
        left = _session_members(p.pid)
        assert left == [], [Path(f"/proc/{q}/cmdline").read_bytes()[:100] for q in left]
    finally:
        try:
            os.killpg(p.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
