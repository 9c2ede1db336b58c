"""Extensions from outside the package: a method, a scenario and a robot type written to tmp_path (never
into mj_saferl/), named by import path, run through run_episode, spawn campaigns, Ray and the CLI."""

import functools
import os
import pathlib
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import mj_saferl
from mj_saferl.config import ConfigError
from mj_saferl.experiments.campaign import run_campaign
from mj_saferl.methods import METHODS, make_method
from mj_saferl.testing import check_method

# the shipped example method (examples/userext/brake.py), copied into a package of the test's own outside mj_saferl
MY_METHOD = (pathlib.Path(__file__).resolve().parent.parent / "examples" / "userext" / "brake.py").read_text()


# a campaign runner of the user's: the usual row plus the option the method saw in the worker
ROWS = """
from mj_saferl.experiments.campaign import run_task


def creep(result):
    return {"creep": result.summary["method_info"]["creep"], "options": str(result.summary["method_options"])}


def row(task):
    return run_task(task, metrics=creep)
"""


@pytest.fixture
def user_pkg(tmp_path, monkeypatch):
    """A package 'userext' on sys.path (and PYTHONPATH, for Ray and subprocesses): the user's own code."""
    pkg = tmp_path / "userext"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "methods.py").write_text(textwrap.dedent(MY_METHOD))
    (pkg / "rows.py").write_text(ROWS)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")]))
    return tmp_path


def _tasks(method, n=2, **over):
    return [
        {"id": f"s{s}", "cell": "c", "robots": 3, "seed": s, "duration": 0.2, "method": method, **over}
        for s in range(n)
    ]


def _creep_campaign(out, **backend):
    """Tasks with method options; the user's runner records what the method got in each worker."""
    from mj_saferl.experiments.campaign import COLUMNS
    from userext.rows import row

    tasks = _tasks("userext.methods:Brake", method_options={"creep": 0.25})
    return run_campaign(
        tasks, out, progress=False, runner=row, columns={**COLUMNS, "creep": float, "options": str}, **backend
    )


def test_method_by_import_path_in_episode_spawn_campaign_and_cli(user_pkg, tmp_path):
    res = mj_saferl.run_episode(mj_saferl.resolve(method="userext.methods:Brake", robots=3, duration=0.2))
    assert res.summary["method"] == "userext.methods:Brake" and res.summary["method_info"]["calls"] > 0
    assert np.all(res.log["controls"] == 0)
    # spawn workers import it by path (a runtime register_method would be unknown there)
    camp = run_campaign(_tasks("userext.methods:Brake"), tmp_path / "camp", workers=2, progress=False)
    assert [r["error"] for r in camp.rows] == ["", ""]
    # its own options dataclass (userext Brake.Options): checked, passed as setup.options, recorded
    res = mj_saferl.run_episode(
        mj_saferl.resolve(method="userext.methods:Brake", robots=3, duration=0.2, method_options={"creep": 0.5}),
        out=tmp_path / "opt",
    )
    assert res.summary["method_options"] == {"creep": 0.5} and res.summary["method_info"]["creep"] == 0.5
    assert np.allclose(np.linalg.norm(res.log["controls"][-1], axis=1), 0.5)
    assert "[method]\nname = \"userext.methods:Brake\"\ncreep = 0.5" in (tmp_path / "opt" / "config.toml").read_text()
    with pytest.raises(ConfigError, match=r"^method.creep: got 2.0, expected 0 to 1 m/s$"):
        mj_saferl.resolve(method="userext.methods:Brake", method_options={"creep": 2})
    with pytest.raises(
        ConfigError,
        match=r"^method.crep: unknown option of method 'userext.methods:Brake' "
        r"\(did you mean 'creep'\?\)",
    ):
        mj_saferl.resolve(method="userext.methods:Brake", method_options={"crep": 0.1})
    camp = _creep_campaign(tmp_path / "camp-opt", workers=2)  # spawn workers
    assert [(r["error"], r["creep"], r["options"]) for r in camp.rows] == [("", 0.25, "{'creep': 0.25}")] * 2
    cli = [sys.executable, "-m", "mj_saferl"]
    out = subprocess.run(
        cli
        + [
            "run",
            "--method",
            "userext.methods:Brake",
            "--robots",
            "3",
            "--duration",
            "0.2",
            "--set",
            "method.creep=0.125",
            "--out",
            str(tmp_path / "run"),
            "--no-figures",
        ],
        capture_output=True,
        text=True,
    )
    assert out.returncode == 0, out.stderr
    assert '[method]\nname = "userext.methods:Brake"\ncreep = 0.125' in (tmp_path / "run" / "config.toml").read_text()
    assert '"creep": 0.125' in (tmp_path / "run" / "summary.json").read_text()
    bad = subprocess.run(
        cli + ["run", "--method", "userext.methods:Brak", "--out", str(tmp_path / "x")], capture_output=True, text=True
    )
    assert bad.returncode != 0 and "has no attribute 'Brak'" in bad.stderr and "Traceback" not in bad.stderr


def test_method_by_import_path_on_ray(user_pkg, tmp_path):
    ray = pytest.importorskip("ray")
    ray.init(
        num_cpus=2,
        include_dashboard=False,
        log_to_driver=False,
        logging_level="ERROR",
        runtime_env={"env_vars": {"PYTHONPATH": os.environ["PYTHONPATH"]}},
    )
    try:
        camp = run_campaign(_tasks("userext.methods:Brake"), tmp_path / "ray", backend="ray", progress=False)
        opt = _creep_campaign(tmp_path / "ray-opt", backend="ray")  # the method's options reach Ray workers
    finally:
        ray.shutdown()
    assert [r["error"] for r in camp.rows] == ["", ""]
    assert [(r["error"], r["creep"], r["options"]) for r in opt.rows] == [("", 0.25, "{'creep': 0.25}")] * 2


def test_unknown_methods_say_what_was_expected():
    with pytest.raises(ConfigError, match=r"did you mean 'orca'"):
        mj_saferl.resolve(method="orcaa", vmax=1.0)
    with pytest.raises(ConfigError, match=r"could not import module 'no_such_pkg.mod'"):
        mj_saferl.resolve(method="no_such_pkg.mod:X")


@pytest.mark.parametrize("name", [n for n, info in METHODS.items() if info.factory is not None])
def test_every_built_in_method_passes_the_conformance_check(name):
    pytest.importorskip("pyrvo")
    pytest.importorskip("clarabel")
    check_method(functools.partial(make_method, name))


class _ReadsInactive:
    def __init__(self, setup):
        self.goals = setup.goals

    def control(self, t, positions, headings, velocities, active):
        return np.tile(np.nanmean(positions, axis=0), (len(positions), 1))  # averages every row, inactive too


class _WrongShape(_ReadsInactive):
    def control(self, t, positions, headings, velocities, active):
        return np.zeros((len(positions), 3))


class _Random(_ReadsInactive):
    def control(self, t, positions, headings, velocities, active):
        return np.random.default_rng().normal(size=(len(positions), 2))


@pytest.mark.parametrize(
    "bad, what", [(_ReadsInactive, "inactive robot"), (_WrongShape, "shape"), (_Random, "different u")]
)
def test_the_conformance_check_catches_broken_methods(bad, what):
    with pytest.raises(AssertionError, match=what):
        check_method(bad, dynamics=("integrator",))
