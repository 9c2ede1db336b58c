"""The standing property of issue 10, with hypothesis: generated configurations and command lines end in
success or one clean line -- never a traceback or an internal error, never a summary.json for an unfinished
run, never ``collision_free = true`` with a logged distance <= r.

The default suite runs a bounded number of examples (~60 s); ``-m slow`` runs the larger profile.
"""

from __future__ import annotations

import io
import json
import math
import tomllib
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import mj_saferl
from mj_saferl import cli
from mj_saferl.config import FIELD_NAMES, ConfigError, resolve, to_toml
from mj_saferl.core.potential import PotentialUndefined
from mj_saferl.experiments.episode import STATUSES
from mj_saferl.safety.audit import NonFiniteError, SafetyViolation
from mj_saferl.sim import ModelError

FAST = settings(max_examples=150, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)
SLOW = settings(max_examples=3000, deadline=None, suppress_health_check=list(HealthCheck))
EP_FAST = settings(max_examples=12, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)
EP_SLOW = settings(max_examples=300, deadline=None, suppress_health_check=list(HealthCheck))
CLI_FAST = settings(max_examples=60, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)
CLI_SLOW = settings(max_examples=400, deadline=None, suppress_health_check=list(HealthCheck))

# -- hostile values --------------------------------------------------------------------------------

NUMBERS = st.one_of(
    st.sampled_from(
        [
            0,
            1,
            -1,
            2,
            3,
            10,
            2**31,
            2**63 - 1,
            -(2**63),
            0.0,
            -0.0,
            1e-308,
            1e-9,
            0.001,
            0.002,
            0.01,
            0.1,
            0.5,
            1.0,
            1.5,
            4.0,
            100.0,
            1e6,
            1e308,
            -1e308,
            math.inf,
            -math.inf,
            math.nan,
        ]
    ),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(2**64), max_value=2**64),
)
STRINGS = st.one_of(
    st.sampled_from(
        [
            "",
            "integrator",
            "unicycle",
            "paper",
            "dense-random",
            "critic",
            "orca",
            "cbf",
            "critic+guard",
            "bearing",
            "fixed",
            "applied",
            "goal",
            "paper-integrator",
            "3",
            "nan",
            "/dev/zero",
            "\x00",
            "é" * 3,
        ]
    ),
    st.text(max_size=12),
)
SCALARS = st.one_of(NUMBERS, st.booleans(), STRINGS, st.none())
VALUES = st.one_of(SCALARS, st.lists(st.one_of(NUMBERS, st.booleans(), st.lists(NUMBERS, max_size=3)), max_size=4))
KEYS = st.one_of(st.sampled_from(FIELD_NAMES), st.sampled_from(["robot", "Robots", "file", "x", ""]))


def _no_constants(name):
    raise ValueError(f"non-standard JSON constant {name}")


# -- configurations ---------------------------------------------------------------------------------


def _config_property(over: dict) -> None:
    try:
        cfg = resolve(**over)
    except ConfigError as exc:
        assert "\n" not in str(exc) and str(exc)
        return
    assert resolve(**{k: v for k, v in cfg.__dict__.items() if v is not None}) == cfg  # resolved is a fixed point
    text = to_toml(cfg)
    assert tomllib.loads(text)  # what it writes, TOML reads


@FAST
@given(st.dictionaries(KEYS, VALUES, max_size=6))
def test_generated_configs_resolve_or_fail_in_one_line(over):
    _config_property(over)


@pytest.mark.slow
@SLOW
@given(st.dictionaries(KEYS, VALUES, max_size=8))
def test_generated_configs_slow(over):
    _config_property(over)


@FAST
@given(st.binary(max_size=200) | st.text(max_size=200).map(lambda s: s.encode("utf-8", "surrogatepass")))
def test_generated_config_files_load_or_fail_in_one_line(tmp_path_factory, data):
    f = tmp_path_factory.mktemp("cfg") / "c.toml"
    f.write_bytes(data)
    try:
        resolve(file=f)
    except ConfigError as exc:
        assert "\n" not in str(exc)


# -- episodes --------------------------------------------------------------------------------------

SMALL = st.fixed_dictionaries(
    {},
    optional={
        "dynamics": st.sampled_from(["integrator", "unicycle"]),
        "robots": st.integers(1, 4),
        "seed": st.integers(0, 2**32),
        "duration": st.sampled_from([0.002, 0.01, 0.05, 0.2, 1e-9]),
        "timestep": st.sampled_from([0.001, 0.002, 0.005, 0.05]),
        "control_period": st.sampled_from([0.002, 0.004, 0.01, 0.05]),
        "alpha": st.sampled_from([0.001, 10.0, 1e6, 1e300]),
        "weight_init_std": st.sampled_from([0.0, 0.1, 1.0, 1e200]),
        "vmax": st.sampled_from([None, 0.5, 2.0, 1e9]),
        "guard": st.booleans(),
        "stop_on_violation": st.booleans(),
        "close_start": st.sampled_from([None, 0.1000001, 0.11, 0.3]),
        "scenario": st.sampled_from(["paper", "antipodal", "head-on", "crossing", "dense-random"]),
        "goal_circle_radius": st.sampled_from([None, 0.6, 2.0, 4.0]),
        "start_box": st.sampled_from([None, 0.2, 1.0, 3.0]),
        "safety_distance": st.sampled_from([0.1, 0.3, 0.99]),
        "method": st.sampled_from(["critic", "critic+guard", "potential-optimal", "cbf"]),
        "log_interval": st.sampled_from([0.002, 0.01, 1.0]),
    },
)


def _episode_property(tmp: Path, over: dict) -> None:
    out = tmp / "run"
    try:
        cfg = resolve(**over)
    except ConfigError:
        return
    err = None
    try:
        res = mj_saferl.run_episode(cfg, out=out, progress=False)
    except (SafetyViolation, NonFiniteError, PotentialUndefined) as exc:
        err, res = exc, getattr(exc, "result", None)
    except (ConfigError, ModelError) as exc:
        assert "\n" not in str(exc)
        assert not out.exists(), "a run refused before it ran must not leave a directory"
        return
    if res is None:  # an error raised without a recorded run: nothing on disk
        assert not out.exists()
        return
    assert out.is_dir() and not list(tmp.glob(".*incomplete*"))
    s = json.loads((out / "summary.json").read_text(), parse_constant=_no_constants)  # strict JSON
    assert s["status"] in STATUSES
    assert (s["status"] == "completed") == (err is None)
    assert s["control_steps"] >= 1 or s["status"] != "completed"
    r = s["safety_distance"]
    log = np.load(out / "log.npz")
    md = log["min_distance"]
    if s["collision_free"] is True:
        assert s["violations"] == 0 and s["robot_contacts"] == 0
        assert s["min_distance"] is None or s["min_distance"] > r
        assert np.all(md[np.isfinite(md)] > r), "collision_free with a logged distance <= r"
    if s["min_distance"] is not None and s["min_distance"] <= r:
        assert s["collision_free"] is False


@EP_FAST
@given(SMALL)
def test_generated_episodes_are_recorded_honestly(tmp_path_factory, over):
    _episode_property(tmp_path_factory.mktemp("ep"), over)


@pytest.mark.slow
@EP_SLOW
@given(SMALL)
def test_generated_episodes_slow(tmp_path_factory, over):
    _episode_property(tmp_path_factory.mktemp("ep"), over)


# -- command lines ---------------------------------------------------------------------------------

FLAG_VALUES = {
    "--robots": ["1", "2", "0", "-1", "x", "1e9", ""],
    "--seed": ["0", "-1", "99999999999999999999", "a"],
    "--duration": ["0.02", "0", "-1", "1e-9", "1e308", "nan", "inf"],
    "--dynamics": ["integrator", "unicycle", ""],
    "--scenario": ["paper", "antipodal", "nope"],
    "--preset": ["paper-integrator", "paper-unicycle", "x"],
    "--set": [
        "alpha=1e308",
        "robots=2",
        "dynamics=unicycle",
        "vmax=-1",
        "x=1",
        "=",
        "starts=[[true, 1]]",
        "seed=-1",
        "guard=true",
        "method=orca",
        "log_interval=1e308",
        "duration=0.02",
        "preset=3",
        "file=x",
    ],
    "--config": ["/dev/zero", "/nonexistent.toml", "/", "/etc/hostname"],
    "--width": ["64", "321", "0", "99999"],
    "--fps": ["10", "0", "1e9", "nan"],
    "--video-seconds": ["1", "1e9", "-1"],
    "--out": ["OUT", ".", "..", "/", "/proc/x", "OUT/../OUT2"],
}
BARE = ["--overwrite", "--no-figures", "--no-progress", "--continue-on-violation", "--video", "--bogus", "--help"]


@st.composite
def argvs(draw):
    cmd = draw(st.sampled_from(["run", "config", "render", "figures", "campaign", "compare", "nope"]))
    argv = [cmd]
    if cmd in ("render", "figures"):
        argv.append(draw(st.sampled_from(["OUT", "/", "/nonexistent", "."])))
    for _ in range(draw(st.integers(0, 4))):
        if draw(st.booleans()):
            flag = draw(st.sampled_from(sorted(FLAG_VALUES)))
            argv += [flag, draw(st.sampled_from(FLAG_VALUES[flag]))]
        else:
            argv.append(draw(st.sampled_from(BARE)))
    if cmd == "run":
        argv += ["--duration", "0.02", "--no-progress", "--no-figures"]  # keep the episodes short
    if cmd in ("campaign", "compare"):
        argv += ["--seeds", "1", "--duration", "0.02", "--workers", "1", "--no-progress"]
        if "--out" not in argv:
            argv += ["--out", "OUT"]
    return argv


def _cli_property(tmp: Path, argv: list[str], monkeypatch) -> None:
    monkeypatch.chdir(tmp)
    argv = [a.replace("OUT", str(tmp / "out")) for a in argv]
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        try:
            code = cli.main(argv)
        except SystemExit as exc:  # argparse: --help (0) or a usage error (2)
            code = exc.code
    e = err.getvalue().strip()
    assert code in cli.EXIT_CODES, (argv, code, e)
    assert code != 1, f"internal error for {argv}: {e}"
    assert "Traceback" not in e and len(e.splitlines()) <= 1, (argv, e)
    for s in tmp.rglob("summary.json"):  # never a claiming summary without a finished run
        data = json.loads(s.read_text(), parse_constant=_no_constants)
        if "status" in data:
            assert data["status"] in STATUSES
    assert not list(Path(tmp).rglob(".*partial-*"))


@CLI_FAST
@given(argvs())
def test_generated_command_lines_end_cleanly(tmp_path_factory, argv):
    mp = pytest.MonkeyPatch()
    try:
        _cli_property(tmp_path_factory.mktemp("cli"), argv, mp)
    finally:
        mp.undo()


@pytest.mark.slow
@CLI_SLOW
@given(argvs())
def test_generated_command_lines_slow(tmp_path_factory, argv):
    mp = pytest.MonkeyPatch()
    try:
        _cli_property(tmp_path_factory.mktemp("cli"), argv, mp)
    finally:
        mp.undo()
