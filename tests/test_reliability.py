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
    """The CLI in a subprocess (signals, environment, file-size limits, a second process)."""
    return subprocess.run(
        [sys.executable, "-m", "mj_saferl", *args],
        cwd=cwd,
        env=ENV,
        capture_output=True,
        text=True,
        timeout=timeout,
        **kw,
    )


def main(*args):
    """The CLI in this process (fast): a CompletedProcess-like result of mj_saferl.cli.main."""
    import io
    from contextlib import redirect_stderr, redirect_stdout

    from mj_saferl import cli as cli_module

    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        try:
            code = cli_module.main(list(args))
        except SystemExit as exc:
            code = exc.code
    return subprocess.CompletedProcess(list(args), code, out.getvalue(), err.getvalue())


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


@pytest.mark.parametrize(
    "over",
    [
        {"duration": 1e-9},
        {"duration": 1e-308},
        {"duration": 0.001},
        {"timestep": 0.01, "control_period": 0.05, "duration": 0.04},
    ],
)
def test_zero_step_runs_are_refused(over):
    with pytest.raises(ConfigError, match=r"duration: got .* expected >= control_period \(at least one control step\)"):
        mj_saferl.resolve(**over)


def test_zero_step_run_refused_by_cli_without_output(tmp_path):
    r = main("run", "--duration", "1e-9", "--out", str(tmp_path / "x"))
    assert r.returncode == 2 and "at least one control step" in one_line(r)
    assert list(tmp_path.iterdir()) == []


def test_single_robot_summary_is_strict_json(tmp_path):
    out = tmp_path / "one"
    r = main("run", "--robots", "1", "--duration", "0.1", "--no-figures", "--out", str(out))
    assert r.returncode == 0, r.stderr
    s = strict_load(out / "summary.json")  # raises on Infinity / NaN
    assert s["min_distance"] is None and s["min_swept_distance"] is None
    assert s["status"] == "completed" and s["steps"] == 50 and s["control_steps"] == 50
    assert "min distance none (no pair)" in r.stdout


def test_every_written_summary_is_strict_json(tmp_path):
    mj_saferl.run_episode(mj_saferl.resolve(robots=3, duration=0.2), out=tmp_path / "r")
    s = strict_load(tmp_path / "r" / "summary.json")
    assert np.isfinite(s["min_distance"]) and s["steps"] == 100


# -- defect 3: one writer per campaign / comparison directory --------------------------------------


def _campaign_argv(out, seeds=40, duration="0.2"):
    return [
        "campaign",
        "--robots",
        "3",
        "--seeds",
        str(seeds),
        "--duration",
        duration,
        "--workers",
        "1",
        "--no-progress",
        "--out",
        str(out),
    ]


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
    first = subprocess.Popen(
        [sys.executable, "-m", "mj_saferl", *_campaign_argv(out, seeds=1000)],
        env=ENV,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        _wait_for(
            lambda: (out / "results.csv").exists() and (out / "results.csv").stat().st_size > 300,
            what="the first campaign's rows",
        )
        second = cli(*_campaign_argv(out, seeds=1000))
        assert second.returncode == 2
        err = one_line(second)
        assert f"is being written by another mj-saferl process (pid {first.pid})" in err, err
        assert first.poll() is None, "the first campaign ended before the second was tried"
        first.send_signal(signal.SIGTERM)  # stops like Ctrl-C, keeping its rows
        first.communicate(timeout=120)
    finally:
        first.kill()
    rows = read_results(out)
    text = (out / "results.csv").read_text()
    lines = text.splitlines()
    assert text.endswith("\n") and len(lines) == len(rows) + 1 and len(rows) >= 2  # none torn, none repeated
    assert len({r["id"] for r in rows}) == len(rows) and all(not r["error"] for r in rows)
    # the lock went with the process: resuming works
    again = cli(*_campaign_argv(out, seeds=2))
    assert again.returncode == 0 and "0 episodes run, 2 already done" in again.stdout, again.stderr
    assert (out / LOCK).exists()


def test_lock_is_exclusive_across_processes_and_reentrant_within_one(tmp_path):
    from mj_saferl.experiments.campaign import DirectoryLocked, lock_dir

    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys, time; from mj_saferl.experiments.campaign import "
            "lock_dir\nwith lock_dir(sys.argv[1]):\n    print('held', flush=True); time.sleep(60)",
            str(tmp_path),
        ],
        env=ENV,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(DirectoryLocked, match=f"pid {holder.pid}"):
            with lock_dir(tmp_path):
                pass
    finally:
        holder.kill()
        holder.wait()
    with lock_dir(tmp_path):  # freed by the kill
        with lock_dir(tmp_path):  # re-entrant in one process (compare -> campaign)
            pass


def test_campaign_refuses_a_foreign_directory_and_a_foreign_results_csv(tmp_path):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "summary.json").write_text('{"mine": true}')
    r = main(*_campaign_argv(mine, seeds=1))
    assert r.returncode == 2 and "is not empty and has no results.csv" in one_line(r)
    assert (mine / "summary.json").read_text() == '{"mine": true}'
    for content in (b"a,b,c\n1,2,3\n", b"\xff\xfe\x00b\x00i\x00n"):
        d = tmp_path / f"foreign{len(content)}"
        d.mkdir()
        (d / "results.csv").write_bytes(content)
        r = main(*_campaign_argv(d, seeds=1))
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
        fields = stat[stat.rindex(")") + 2 :].split()
        if fields[0] != "Z" and int(fields[3]) == sid:  # state, ppid, pgrp, session
            out.append(int(p.name))
    return out


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_sigkilled_campaign_leaves_no_survivors(tmp_path):
    import signal
    import time

    out = tmp_path / "camp"
    # long enough to outlive the waits below on an idle machine (200 x 5 s episodes took under 3 s in round 5)
    argv = _campaign_argv(out, seeds=5000, duration="20")
    argv[argv.index("--workers") + 1] = "2"
    p = subprocess.Popen(
        [sys.executable, "-m", "mj_saferl", *argv],
        env=ENV,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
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


# -- defect 4: every artefact complete or absent ---------------------------------------------------


def _limited(nbytes):
    """preexec_fn: a file-size limit (RLIMIT_FSIZE, SIGXFSZ ignored: writes fail with EFBIG, as on a full disk)."""
    import resource
    import signal

    def fn():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (nbytes, nbytes))

    return fn


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("rel") / "run"
    mj_saferl.run_episode(mj_saferl.resolve(robots=3, duration=1.0), out=d)
    return d


def _partials(d: Path) -> list:
    return [p.name for p in Path(d).rglob(".*partial-*")] + [p.name for p in Path(d).glob(".*incomplete-*")]


def test_run_on_a_full_disk_exits_5_and_leaves_nothing(tmp_path):
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "mj_saferl",
            "run",
            "--robots",
            "10",
            "--duration",
            "3",
            "--no-progress",
            "--out",
            str(tmp_path / "x"),
        ],
        env=ENV,
        capture_output=True,
        text=True,
        preexec_fn=_limited(20_000),
        timeout=300,
    )
    assert r.returncode == 5, r.stderr
    assert "File too large" in one_line(r)
    assert list(tmp_path.iterdir()) == []


def test_render_on_a_full_disk_exits_5_without_a_video(run_dir, tmp_path):
    out = tmp_path / "v.mp4"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "mj_saferl",
            "render",
            str(run_dir),
            "--out",
            str(out),
            "--width",
            "320",
            "--height",
            "240",
            "--fps",
            "10",
            "--no-progress",
        ],
        env=ENV,
        capture_output=True,
        text=True,
        preexec_fn=_limited(8_000),
        timeout=300,
    )
    assert r.returncode == 5, r.stderr
    assert "cannot write" in one_line(r) and "video" not in r.stdout
    assert list(tmp_path.iterdir()) == []


class _FakeWriter:
    """An imageio writer stand-in that writes bytes and can fail."""

    def __init__(self, path, fail_at=None, payload=b"\x00\x00\x00\x08free"):
        self.path, self.fail_at, self.n, self.payload = path, fail_at, 0, payload

    def append_data(self, frame):
        self.n += 1
        with open(self.path, "ab") as fh:
            fh.write(self.payload)
        if self.fail_at is not None and self.n >= self.fail_at:
            raise OSError(28, "No space left on device")

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


@pytest.mark.parametrize("fail_at,msg", [(3, "No space left on device"), (None, "no ftyp, moov, mdat box")])
def test_a_failed_or_unplayable_video_is_never_kept(run_dir, tmp_path, monkeypatch, fail_at, msg):
    import imageio.v2 as imageio

    from mj_saferl.artefacts import WriteError
    from mj_saferl.viz.render import render_video

    monkeypatch.setattr(imageio, "get_writer", lambda path, **kw: _FakeWriter(path, fail_at))
    out = tmp_path / "v.mp4"
    with pytest.raises(WriteError, match=msg):
        render_video(run_dir, out, width=64, height=64, fps=5, video_seconds=1, progress=False)
    assert list(tmp_path.iterdir()) == []


def test_mp4_check_accepts_a_real_video_and_refuses_a_truncated_one(run_dir, tmp_path):
    from mj_saferl.artefacts import mp4_problem
    from mj_saferl.viz.render import render_video

    v = render_video(run_dir, tmp_path / "v.mp4", width=64, height=64, fps=5, video_seconds=1, progress=False)
    assert mp4_problem(v) is None
    data = v.read_bytes()
    cut = tmp_path / "cut.mp4"
    cut.write_bytes(data[: len(data) // 2])
    assert "runs past the end" in mp4_problem(cut)


@pytest.mark.parametrize("exc", [OSError(28, "No space left on device"), KeyboardInterrupt()])
def test_figures_are_all_or_nothing(run_dir, tmp_path, monkeypatch, exc):
    from matplotlib.figure import Figure

    from mj_saferl.artefacts import WriteError
    from mj_saferl.viz.figures import write_figures

    real, calls = Figure.savefig, []

    def savefig(self, path, *a, **k):
        calls.append(path)
        if len(calls) == 3:
            raise exc
        return real(self, path, *a, **k)

    monkeypatch.setattr(Figure, "savefig", savefig)
    with pytest.raises(WriteError if isinstance(exc, OSError) else KeyboardInterrupt):
        write_figures(run_dir, out_dir=tmp_path / "figs")
    assert list((tmp_path / "figs").iterdir()) == []  # not 2 of 4, no partial file


def test_atomic_text_write_under_a_size_limit_leaves_no_file(tmp_path):
    code = (
        "import sys\nfrom mj_saferl.artefacts import write_text, WriteError\n"
        "try:\n    write_text(sys.argv[1], 'x' * 100_000)\nexcept WriteError as e:\n    print(e); sys.exit(5)\n"
    )
    r = subprocess.run(
        [sys.executable, "-c", code, str(tmp_path / "summary.json")],
        env=ENV,
        capture_output=True,
        text=True,
        preexec_fn=_limited(10_000),
    )
    assert r.returncode == 5 and "File too large" in r.stdout, (r.stdout, r.stderr)
    assert list(tmp_path.iterdir()) == []


# -- defect 7: sizes checked up front, with the number ---------------------------------------------


@pytest.mark.parametrize(
    "over,msg",
    [
        ({"robots": 10_000_000}, r"robots: got 10000000, expected 1 to 10,000"),
        ({"robots": 100_000}, r"robots: got 100000, expected 1 to 10,000"),
        ({"robots": 2**63 - 1}, r"robots: got 9223372036854775807"),
        (
            {"duration": 1e6},
            r"duration: 1e\+06 s of 10 robots logged every 0.01 s needs .* GiB of log, expected at most 4 GiB",
        ),
        ({"duration": 1e308}, r"duration: got 1e\+308, expected at most"),
        ({"log_interval": 1e308}, r"log_interval: got 1e\+308, expected at most 1e\+08 s"),
        ({"log_interval": 100.0}, r"log_interval: got 100.0, expected at most duration = 20.0 s"),
        ({"start_box": 1e308}, r"start_box: got 1e\+308, expected at most 1e\+06 m"),
        ({"goal_circle_radius": 1e308}, r"goal_circle_radius: got 1e\+308"),
        ({"start_separation": 1e308}, r"start_separation: got 1e\+308"),
        ({"detection_radius": 1e308}, r"detection_radius: got 1e\+308"),
        ({"control_period": 1e308}, r"control_period: got 1e\+308, expected at most 1e\+08 s"),
        ({"seed": -1}, r"seed: got -1, expected 0 to 2\*\*63 - 1"),
    ],
)
def test_size_limits_refused_up_front(over, msg):
    import time

    t = time.perf_counter()
    with pytest.raises(ConfigError, match=msg):
        mj_saferl.resolve(**over)
    assert time.perf_counter() - t < 5.0


def test_config_file_size_is_bounded(tmp_path):
    import time

    t = time.perf_counter()
    r = main("config", "--config", "/dev/zero")
    assert r.returncode == 2 and "larger than 16 MiB" in one_line(r)
    assert time.perf_counter() - t < 30


@pytest.mark.parametrize(
    "args,msg",
    [
        (["--fps", "1e9"], r"--fps: got 1000000000.0, expected > 0 and <= 240"),
        (["--video-seconds", "1e9"], r"--video-seconds: got 1000000000.0, expected > 0 and <= 3600"),
        (["--video-seconds", "3600", "--fps", "240"], r"864,000 frames, expected at most 100,000"),
        (["--width", "321"], r"--width: got 321, expected an even number of pixels"),
        (["--height", "8"], r"--height: got 8"),
    ],
)
def test_render_sizes_refused_up_front(run_dir, args, msg):
    r = main("render", str(run_dir), *args)
    assert r.returncode == 2 and re_search(msg, one_line(r)), r.stderr
    assert not (run_dir / "video.mp4").exists()


def re_search(pattern, text):
    import re

    return re.search(pattern, text) is not None


def test_start_placement_is_linear_and_unchanged():
    """10,000 starts placed by the grid-accelerated rejection sampler; the same points as the all-pairs test."""
    import time

    from mj_saferl.scenarios import random_starts

    def reference(n, half, sep, rng, tries=200):  # the original O(n^2) sampler
        pts = np.empty((n, 2))
        for i in range(n):
            for _ in range(tries):
                c = rng.uniform(-half, half, size=2)
                if i == 0 or np.min(np.linalg.norm(pts[:i] - c, axis=1)) > sep:
                    pts[i] = c
                    break
        return pts

    for seed in range(3):
        a = random_starts(300, 6.0, 0.5, np.random.default_rng(seed))
        b = reference(300, 6.0, 0.5, np.random.default_rng(seed))
        np.testing.assert_array_equal(a, b)
    t = time.perf_counter()
    p = random_starts(10_000, 80.0, 0.5, np.random.default_rng(0))
    dt = time.perf_counter() - t
    from scipy.spatial import cKDTree

    d, _ = cKDTree(p).query(p, k=2)
    assert d[:, 1].min() > 0.5
    assert dt < 5.0, dt  # ~0.4 s idle (scripts/hostile_trials.py prints it); the O(N^2) one took minutes at 1e5


# -- defect 8: one line and a documented exit code for every failure ------------------------------


def _bad_file(tmp_path, name, data: bytes) -> str:
    f = tmp_path / name
    f.write_bytes(data)
    return str(f)


@pytest.mark.parametrize(
    "case",
    [
        "seed",
        "robots",
        "overflow",
        "utf16",
        "binary",
        "deep",
        "preset3",
        "setdyn",
        "bad_set_deep",
        "unknown_flag",
        "bad_int",
    ],
)
def test_config_failures_are_one_line(tmp_path, case):
    argv = {
        "seed": ["config", "--set", "seed=-1"],
        "robots": ["config", "--set", "robots=9223372036854775807"],
        "overflow": ["config", "--set", "duration=1e308"],
        "utf16": ["config", "--config", _bad_file(tmp_path, "c.toml", "robots = 3\n".encode("utf-16"))],
        "binary": ["config", "--config", _bad_file(tmp_path, "c.toml", bytes(range(256)))],
        "deep": ["config", "--config", _bad_file(tmp_path, "c.toml", b"starts = " + b"[" * 5000 + b"]" * 5000)],
        "preset3": ["config", "--config", _bad_file(tmp_path, "c.toml", b"preset = 3\n")],
        "setdyn": ["config", "--set", "dynamics=unicycle", "--dynamics", "integrator"],
        "bad_set_deep": ["config", "--set", "starts=" + "[" * 5000 + "]" * 5000],
        "unknown_flag": ["run", "--robtos", "3"],
        "bad_int": ["run", "--robots", "three"],
    }[case]
    r = main(*argv)
    assert r.returncode == 2, (r.returncode, r.stderr)
    one_line(r)


def test_documented_set_dynamics_form_works():
    r = main("config", "--set", "dynamics=unicycle")
    assert r.returncode == 0 and 'dynamics = "unicycle"' in r.stdout, r.stderr


@pytest.mark.parametrize(
    "damage",
    [
        "missing_log",
        "truncated",
        "bitflip",
        "empty",
        "missing_key",
        "wrong_shape",
        "bad_summary",
        "summary_list",
        "broken_model",
        "nan_positions",
        "not_a_dir",
    ],
)
def test_bad_run_directories_are_one_line(run_dir, tmp_path, damage):
    import shutil

    d = tmp_path / "r"
    shutil.copytree(run_dir, d)
    log = d / "log.npz"
    if damage == "missing_log":
        log.unlink()
    elif damage == "truncated":
        log.write_bytes(log.read_bytes()[:300])
    elif damage == "bitflip":
        b = bytearray(log.read_bytes())
        for i in range(100, len(b), 97):
            b[i] ^= 0xFF
        log.write_bytes(bytes(b))
    elif damage == "empty":
        log.write_bytes(b"")
    elif damage in ("missing_key", "wrong_shape", "nan_positions"):
        z = dict(np.load(log))
        if damage == "missing_key":
            del z["positions"]
        elif damage == "wrong_shape":
            z["positions"] = z["positions"][:, :2]
        else:
            z["positions"][5:, 1] = np.nan
        np.savez(log, **z)
    elif damage == "bad_summary":
        (d / "summary.json").write_text('{"min_distance": Infinity')
    elif damage == "summary_list":
        (d / "summary.json").write_text("[1, 2]")
    elif damage == "broken_model":
        (d / "model.xml").write_text("<mujoco><worldbody><body>")
    elif damage == "not_a_dir":
        d = tmp_path / "nothing-here"
    for cmd in (
        ["figures", str(d), "--out", str(tmp_path / "figs")],
        ["render", str(d), "--out", str(tmp_path / "v.mp4"), "--width", "64", "--height", "64"],
    ):
        if damage != "broken_model" or cmd[0] == "render":
            r = main(*cmd)
            assert r.returncode == 2, (cmd[0], r.returncode, r.stderr)
            one_line(r)
    assert (
        not (tmp_path / "v.mp4").exists() and not list((tmp_path / "figs").glob("*.png"))
        if (tmp_path / "figs").exists()
        else True
    )


@pytest.mark.parametrize("case", ["proc", "long_name", "under_file", "readonly"])
def test_unusable_out_paths_are_one_line_before_simulating(tmp_path, case):
    import time

    if case == "readonly":
        if os.geteuid() == 0:
            pytest.skip("root writes into read-only directories")  # the other three cases still run as root
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o555)
    out = {
        "proc": "/proc/mj_saferl_test/run",
        "long_name": str(tmp_path / ("x" * 300)),
        "under_file": str(tmp_path / "afile" / "run"),
        "readonly": str(tmp_path / "ro" / "run"),
    }[case]
    (tmp_path / "afile").write_text("x")
    t = time.perf_counter()
    r = main("run", "--duration", "30", "--no-progress", "--out", out)
    assert r.returncode == 2, r.stderr
    assert "out: cannot create" in one_line(r)
    assert time.perf_counter() - t < 60  # refused before the 30 s episode


def test_bad_mujoco_gl(tmp_path):
    env = {**ENV, "MUJOCO_GL": "bogus"}
    r = subprocess.run(  # the critic alone: resolving needs no MuJoCo
        [sys.executable, "-m", "mj_saferl", "config", "--method", "critic"], env=env, capture_output=True, text=True
    )
    assert r.returncode == 0 and "dynamics" in r.stdout, r.stderr
    # the default (critic-sat, guard): the guard's step-size check reads the robot file's servo lag with MuJoCo
    r = subprocess.run([sys.executable, "-m", "mj_saferl", "config"], env=env, capture_output=True, text=True)
    assert r.returncode == 6 and "MUJOCO_GL" in one_line(r)
    r = subprocess.run(
        [sys.executable, "-m", "mj_saferl", "run", "--duration", "0.1"], env=env, capture_output=True, text=True
    )
    assert r.returncode == 6 and "MUJOCO_GL: got 'bogus'" in one_line(r)


def test_missing_optional_extra_names_the_install(tmp_path):
    fake = tmp_path / "site"
    fake.mkdir()
    (fake / "pyrvo.py").write_text("raise ImportError(\"No module named 'pyrvo'\", name='pyrvo')\n")
    env = {**ENV, "PYTHONPATH": f"{fake}{os.pathsep}{ROOT}"}
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "mj_saferl",
            "run",
            "--robots",
            "2",
            "--duration",
            "0.1",
            "--set",
            "method=orca",
            "--set",
            "vmax=1",
        ],
        env=env,
        capture_output=True,
        text=True,
    )
    assert r.returncode == 6, r.stderr
    assert "pip install 'mj-saferl[baselines]'" in one_line(r)


def test_non_finite_run_writes_its_directory_with_a_status(tmp_path):
    out = tmp_path / "nf"
    r = main(
        "run",
        "--robots",
        "3",
        "--duration",
        "0.5",
        "--set",
        "alpha=1.7e308",
        "--set",
        "weight_init_std=1.0",
        "--out",
        str(out),
    )
    assert r.returncode == 3, r.stderr
    assert "became non-finite" in one_line(r)
    s = strict_load(out / "summary.json")
    assert s["status"] == "non_finite" and s["collision_free"] is None
    assert not list(out.glob("*.png"))


def test_potential_undefined_with_continue_on_violation_stops_with_a_status(tmp_path):
    out = tmp_path / "pu"
    cfg = tmp_path / "c.toml"
    # head-on, R barely above r and a 50 ms control period: a control step finds the pair inside r
    cfg.write_text(
        "robots = 2\nstarts = [[-1.0, 0.0], [1.0, 0.0]]\ngoals = [[1.0, 0.0], [-1.0, 0.0]]\n"
        "detection_radius = 0.12\ncontrol_period = 0.05\nduration = 3.0\nlearning = \"paper\"\n"
        'method = "critic"\nvmax = "none"\n'  # the critic alone, no limit (the default critic-sat refuses R = 0.12)
    )
    r = main("run", "--config", str(cfg), "--continue-on-violation", "--no-figures", "--out", str(out))
    assert r.returncode == 3, (r.stdout, r.stderr)
    assert "repulsive potential (10) undefined" in one_line(r)
    s = strict_load(out / "summary.json")
    assert s["status"] == "potential_undefined" and s["collision_free"] is False and s["violations"] >= 1


def test_ctrl_c_is_one_line_exit_130(tmp_path):
    import signal
    import time

    p = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "mj_saferl",
            "run",
            "--duration",
            "600",
            "--no-progress",
            "--out",
            str(tmp_path / "long"),
        ],
        env=ENV,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    try:
        _wait_for(lambda: list(tmp_path.glob(".long.incomplete-*")), what="the run to start")
        time.sleep(1.0)
        p.send_signal(signal.SIGINT)
        o, e = p.communicate(timeout=60)
    finally:
        p.kill()
    assert p.returncode == 130, e
    # a cold numba cache adds the compile notice (and, if it finished, its "compiled" line): under load the
    # signal can land before, during or after the compile; every other line is a defect
    lines = [ln for ln in e.strip().splitlines() if not ln.startswith("mj-saferl: compiling the kernel")]
    lines = [ln for ln in lines if not ln.startswith("mj-saferl: kernel compiled in")]
    assert "Traceback" not in e and len(lines) == 1 and "interrupted" in lines[0], e
    assert list(tmp_path.iterdir()) == []


# -- defect 9: accepted but wrong ----------------------------------------------------------------


@pytest.mark.parametrize(
    "argv,msg",
    [
        (["campaign", "--seeds", "0"], "--seeds: got 0, expected >= 1"),
        (["campaign", "--seeds", "-3"], "--seeds: got -3"),
        (["campaign", "--modes", ""], "--modes: got '', expected one or more"),
        (["campaign", "--dynamics", ""], "--dynamics: got '', expected one or more"),
        (["campaign", "--first-seed", "-1"], "--first-seed: got -1, expected >= 0"),
        (["campaign", "--set", "robots=5"], "--set robots: the campaign sets robots per cell, expected --robots"),
        (["compare", "--seed-start", "-5"], "--first-seed: got -5, expected >= 0"),
        (["compare", "--methods", ""], "--methods: got '', expected one or more"),
        (["run", "--video"], "--video: given without --out"),
    ],
)
def test_accepted_but_wrong_is_now_refused(tmp_path, argv, msg):
    if argv[0] in ("campaign", "compare"):
        argv = [*argv, "--out", str(tmp_path / "o")]
    r = main(*argv)
    assert r.returncode == 2 and msg in one_line(r), r.stderr
    assert not (tmp_path / "o" / "results.csv").exists()


@pytest.mark.parametrize(
    "over,msg",
    [
        ({"dynamics": ""}, "dynamics: got '', expected one of"),
        ({"robots": 2, "starts": [[True, False], [1.0, 2.0]]}, "starts: got .* expected a list of numbers"),
        ({"guard_gamma": 0.0}, "guard_gamma: got 0.0, expected 0 < gamma <= 1"),
        ({"guard_gamma": -1.0}, "guard_gamma: got -1.0"),
    ],
)
def test_accepted_but_wrong_configs_are_refused(over, msg):
    with pytest.raises(ConfigError, match=msg):
        mj_saferl.resolve(**over)


def test_campaign_preset_is_used(tmp_path):
    from mj_saferl.experiments.campaign import read_results

    out = tmp_path / "c"
    r = main(
        "campaign",
        "--preset",
        "paper-unicycle",
        "--robots",
        "2",
        "--seeds",
        "1",
        "--duration",
        "0.1",
        "--workers",
        "1",
        "--no-progress",
        "--out",
        str(out),
    )
    assert r.returncode == 0, r.stderr
    (row,) = read_results(out)
    assert row["dynamics"] == "unicycle" and not row["error"], row
    r = main("campaign", "--preset", "paper-unicycle", "--dynamics", "integrator", "--out", str(tmp_path / "d"))
    assert r.returncode == 2 and "expected the preset's dynamics" in one_line(r)


def test_bad_input_table_names_real_tests():
    """docs/safety.md's "Bad input" table is checked against the tests: every test it names exists."""
    import re

    text = (ROOT / "docs" / "safety.md").read_text()
    section = text[text.index("## Bad input") : text.index("## The campaign")]
    named = set(re.findall(r"`(tests/[\w/]+\.py)::(\w+)`", section))
    assert len(named) >= 30
    for path, name in sorted(named):
        src = (ROOT / path).read_text()
        assert re.search(rf"^def {name}\(", src, re.M), f"docs/safety.md names {path}::{name}, which does not exist"


def test_render_never_replaces_a_file_that_is_not_a_video(run_dir, tmp_path):
    thesis = tmp_path / "thesis.tex"
    thesis.write_text("years of work")
    r = main("render", str(run_dir), "--out", str(thesis), "--width", "64", "--height", "64")
    assert r.returncode == 2 and "exists and is not an MP4 video" in one_line(r)
    assert thesis.read_text() == "years of work"


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_signal_during_start_up_is_one_line_exit_130(tmp_path, sig):
    import signal

    p = subprocess.Popen(
        [sys.executable, "-m", "mj_saferl", "run", "--duration", "600", "--no-progress", "--out", str(tmp_path / "x")],
        env=ENV,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )

    def importing_numpy():  # our handlers are in place (numpy comes after them), numba is still to come
        try:
            return "numpy" in Path(f"/proc/{p.pid}/maps").read_text()
        except OSError:
            return False

    _wait_for(importing_numpy, timeout=60, what="the start-up imports")
    p.send_signal(getattr(signal, sig))
    try:
        _, err = p.communicate(timeout=120)
    finally:
        p.kill()
    assert p.returncode == 130, (p.returncode, err)
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1 and "interrupted" in err
    assert list(tmp_path.iterdir()) == []
