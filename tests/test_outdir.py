"""Defect 1 of issue 10: --overwrite replaces only a run directory this tool wrote; everything else is refused
with one line before anything runs, and nothing is deleted."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import mj_saferl
from mj_saferl.config import ConfigError
from mj_saferl.experiments import outdir

CFG = dict(robots=2, duration=0.1)
ROOT = Path(__file__).parents[1]


@pytest.fixture
def rmtree_calls(monkeypatch):
    """shutil.rmtree replaced by a recorder (nothing is deleted); the list of its calls."""
    calls = []
    monkeypatch.setattr(shutil, "rmtree", lambda path, *a, **k: calls.append(Path(path)))
    return calls


def _cli(cwd, *args):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run(
        [
            sys.executable,
            "-m",
            "mj_saferl",
            "run",
            "--robots",
            "2",
            "--duration",
            "0.1",
            "--no-figures",
            "--no-progress",
            *args,
        ],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
    )


def _tree(d: Path) -> list:
    return sorted(str(p.relative_to(d)) for p in d.rglob("*"))


def _foreign(d: Path) -> Path:
    d.mkdir(parents=True, exist_ok=True)
    (d / "thesis.tex").write_text("years of work")
    (d / "data").mkdir(exist_ok=True)
    (d / "data" / "a.csv").write_text("1,2\n")
    return d


@pytest.mark.parametrize("target", [".", ".."])
def test_cli_out_cwd_or_parent_with_overwrite_deletes_nothing(tmp_path, target):
    home = _foreign(tmp_path / "parent")
    cwd = _foreign(home / "work")
    before = _tree(home)
    r = _cli(cwd, "--out", target, "--overwrite")
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert ("is the current directory" if target == "." else "is an ancestor of the current directory") in r.stderr
    assert _tree(home) == before


def test_cli_out_dot_refused_even_when_cwd_is_empty(tmp_path):
    cwd = tmp_path / "empty"
    cwd.mkdir()
    r = _cli(cwd, "--out", ".")
    assert r.returncode == 2 and "is the current directory" in r.stderr, r.stderr
    assert list(cwd.iterdir()) == [] and not list(tmp_path.glob(".*incomplete*"))


@pytest.mark.parametrize("out", ["/", "/tmp/..", "//"])
def test_root_is_never_removed(rmtree_calls, out):
    with pytest.raises(ConfigError, match="is a filesystem root"):
        mj_saferl.run_episode(mj_saferl.resolve(**CFG), out=out, overwrite=True)
    assert rmtree_calls == []


def test_home_dir_is_refused(tmp_path, monkeypatch, rmtree_calls):
    home = _foreign(tmp_path / "home")
    monkeypatch.setenv("HOME", str(home))
    with pytest.raises(ConfigError, match="is the home directory"):
        mj_saferl.run_episode(mj_saferl.resolve(**CFG), out=home, overwrite=True)
    assert rmtree_calls == [] and (home / "thesis.tex").exists()


def test_ancestor_of_cwd_is_refused_from_python(tmp_path, monkeypatch, rmtree_calls):
    deep = tmp_path / "a" / "b"
    deep.mkdir(parents=True)
    monkeypatch.chdir(deep)
    with pytest.raises(ConfigError, match="ancestor of the current directory"):
        mj_saferl.run_episode(mj_saferl.resolve(**CFG), out=tmp_path / "a", overwrite=True)
    assert rmtree_calls == []


def test_symlink_out_is_refused_before_simulating(tmp_path):
    real = tmp_path / "real"
    mj_saferl.run_episode(mj_saferl.resolve(**CFG), out=real)
    link = tmp_path / "link"
    link.symlink_to(real, target_is_directory=True)
    before = _tree(real)
    for overwrite in (False, True):
        with pytest.raises(ConfigError, match="is a symlink"):
            mj_saferl.run_episode(mj_saferl.resolve(**CFG), out=link, overwrite=overwrite)
    assert link.is_symlink() and _tree(real) == before
    # a symlink to an empty directory too (the old code simulated, then failed to rename over it)
    empty = tmp_path / "empty"
    empty.mkdir()
    (tmp_path / "link2").symlink_to(empty, target_is_directory=True)
    r = _cli(tmp_path, "--out", "link2")
    assert r.returncode == 2 and "is a symlink" in r.stderr and "Traceback" not in r.stderr, r.stderr


def test_foreign_nonempty_dir_is_refused_with_overwrite(tmp_path, rmtree_calls):
    d = _foreign(tmp_path / "mine")
    before = _tree(d)
    with pytest.raises(ConfigError, match="no .mj_saferl-run marker.*refusing to replace it even with overwrite=True"):
        mj_saferl.run_episode(mj_saferl.resolve(**CFG), out=d, overwrite=True)
    assert _tree(d) == before and rmtree_calls == []
    # a marker alone (e.g. copied into a tree) is not enough: a run directory has summary.json/config.toml
    # and no sub-directories
    outdir.write_marker(d)
    with pytest.raises(ConfigError, match="has the marker but no summary.json, config.toml"):
        mj_saferl.run_episode(mj_saferl.resolve(**CFG), out=d, overwrite=True)
    (d / "summary.json").write_text("{}")
    (d / "config.toml").write_text("")
    with pytest.raises(ConfigError, match=r"holds sub-directories \(data\)"):
        mj_saferl.run_episode(mj_saferl.resolve(**CFG), out=d, overwrite=True)
    assert (d / "data" / "a.csv").exists() and rmtree_calls == []


def test_file_as_out_is_refused(tmp_path):
    f = tmp_path / "f"
    f.write_text("x")
    with pytest.raises(ConfigError, match="exists and is not a directory"):
        mj_saferl.run_episode(mj_saferl.resolve(**CFG), out=f, overwrite=True)
    assert f.read_text() == "x"


def test_genuine_rerun_with_overwrite_replaces_the_run(tmp_path):
    out = tmp_path / "run"
    r = _cli(tmp_path, "--out", "run")
    assert r.returncode == 0, r.stderr
    assert outdir.has_marker(out) and (out / "summary.json").exists()
    (out / "video.mp4").write_bytes(b"old artefact of this run")  # artefacts of the run are replaced with it
    first = (out / "summary.json").stat().st_mtime_ns
    r = _cli(tmp_path, "--out", "run", "--overwrite", "--seed", "3")
    assert r.returncode == 0, r.stderr
    assert outdir.has_marker(out) and not (out / "video.mp4").exists()
    assert (out / "summary.json").stat().st_mtime_ns != first and '"seed": 3' in (out / "summary.json").read_text()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]  # no temporary or moved-aside directory left
    # without --overwrite, the existing run is kept
    r = _cli(tmp_path, "--out", "run")
    assert r.returncode == 2 and "exists and is not empty" in r.stderr


def test_temporary_dir_is_beside_the_target_and_never_the_target(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for out in ("run", "./run", "sub/../run", str(tmp_path / "run")):
        tmp = outdir.prepare_out(Path(out), overwrite=False)
        assert tmp.parent == tmp_path and tmp.name == f".run.incomplete-{os.getpid()}"
        assert outdir.has_marker(tmp)
        shutil.rmtree(tmp)


def test_stale_incomplete_dirs_of_dead_processes_are_cleaned(tmp_path):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    stale = tmp_path / f".run.incomplete-{dead.pid}"
    live = tmp_path / f".run.incomplete-{os.getppid()}"
    unmarked = tmp_path / f".run.incomplete-{dead.pid + 1000000}"
    for d in (stale, live, unmarked):
        d.mkdir()
    outdir.write_marker(stale)
    outdir.write_marker(live)
    mj_saferl.run_episode(mj_saferl.resolve(**CFG), out=tmp_path / "run")
    assert not stale.exists()  # ours (marker) and its process is gone
    assert live.exists()  # its process still runs
    assert unmarked.exists()  # not recognisably ours
