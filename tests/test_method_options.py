"""Per-method options: the [method] TOML table, --set method.KEY=VALUE and Config(method_options=...), each
checked by the method's own options dataclass; the flat keys of release 0.1 as deprecated aliases."""

import dataclasses
import subprocess
import sys
import warnings

import pytest

import mj_saferl
from mj_saferl.config import ConfigError, load_toml, resolve, to_toml
from mj_saferl.methods import (
    METHODS,
    ConfigDeprecationWarning,
    MethodSetup,
    build_options,
    make_method,
    options_type,
    register_method,
)
from mj_saferl.methods.cbf import CbfOptions
from mj_saferl.methods.orca import OrcaOptions


def test_built_in_options_dataclasses_and_their_defaults():
    assert options_type("orca") is OrcaOptions and options_type("cbf") is CbfOptions
    assert options_type("critic") is None
    assert resolve(method="orca", vmax=1.0).method_options == {"si_projection": 0.05, "time_horizon": 2.0}
    assert resolve(method="cbf", vmax=1.0).method_options == {
        "si_projection": 0.05,
        "gamma": 10.0,
        "class_k": "linear",
        "joint": True,
        "gain": 1.0,
        "nominal_speed": None,
        "barrier_distance": None,
    }
    assert resolve().method_options is None  # the critic has none (its settings are Config fields)


def test_toml_table_round_trips_and_merges_with_overrides(tmp_path):
    f = tmp_path / "c.toml"
    f.write_text('robots = 4\nvmax = 1.0\n[method]\nname = "orca"\ntime_horizon = 3\n')
    assert load_toml(f)["method"] == "orca" and load_toml(f)["method_options"] == {"time_horizon": 3}
    cfg = resolve(file=f, method_options={"si_projection": 0.1})  # key by key: the file's time_horizon stays
    assert cfg.method == "orca" and cfg.method_options == {"si_projection": 0.1, "time_horizon": 3.0}
    text = to_toml(cfg)
    assert text.rstrip().endswith('[method]\nname = "orca"\nsi_projection = 0.1\ntime_horizon = 3.0')
    (tmp_path / "again.toml").write_text(text)
    assert resolve(file=tmp_path / "again.toml") == cfg
    # a [method] table without name: options for the method named elsewhere
    f.write_text('vmax = 1.0\n[method]\ngamma = 4.0\n')
    assert resolve(file=f, method="cbf").method_options["gamma"] == 4.0


@pytest.mark.parametrize(
    "method, options, message",
    [
        (
            "orca",
            {"time_horizn": 1.0},
            r"^method.time_horizn: unknown option of method 'orca' \(did you mean "
            r"'time_horizon'\?\), expected one of \['si_projection', 'time_horizon'\]$",
        ),
        ("orca", {"gamma": 1.0}, r"^method.gamma: unknown option of method 'orca', expected one of"),
        ("orca", {"time_horizon": 0.0}, r"^method.time_horizon: got 0.0, expected > 0 s$"),
        ("cbf", {"gamma": -2}, r"^method.gamma: got -2.0, expected > 0 1/s$"),
        ("cbf", {"gamma": "fast"}, r"^method.gamma: got 'fast', expected a number$"),
        ("cbf", {"si_projection": True}, r"^method.si_projection: got True, expected a number$"),
        ("cbf", {"si_projection": 1e7}, r"^method.si_projection: got 10000000.0, expected at most 1e\+06 m$"),
        (
            "critic",
            {"alpha": 0.1},
            r"^method.alpha: method 'critic' takes no options \(the critic's settings are "
            r"Config fields",
        ),
    ],
)
def test_bad_options_are_one_line_errors_naming_the_key(method, options, message):
    with pytest.raises(ConfigError, match=message):
        resolve(method=method, vmax=1.0, method_options=options)


def test_a_directly_built_config_is_checked_too():
    with pytest.raises(ConfigError, match=r"method.tau: unknown option of method 'orca'"):
        mj_saferl.run_episode(mj_saferl.Config(method="orca", vmax=1.0, method_options={"tau": 1.0}), out=None)


def test_flat_keys_of_release_0_1_map_with_one_warning_each(tmp_path):
    with pytest.warns(ConfigDeprecationWarning, match=r"cbf_gamma: a flat key of release 0.1, write method.gamma"):
        cfg = resolve(method="cbf", vmax=1.0, cbf_gamma=5.0)
    assert cfg.method_options["gamma"] == 5.0
    with pytest.warns(ConfigDeprecationWarning, match=r"ignored: method 'critic' has no such option"):
        assert resolve(method="critic", orca_time_horizon=3.0).method_options is None
    with warnings.catch_warnings(record=True) as seen:  # an old config.toml (all three flat keys) still runs
        warnings.simplefilter("always")
        f = tmp_path / "old.toml"
        f.write_text('method = "orca"\nvmax = 1.0\norca_time_horizon = 4.0\ncbf_gamma = 10.0\nsi_projection = 0.2\n')
        cfg = resolve(file=f, method_options={"time_horizon": 5.0})  # the new spelling wins
    assert cfg.method_options == {"si_projection": 0.2, "time_horizon": 5.0}
    assert sorted(str(w.message).split(":")[0] for w in seen) == ["cbf_gamma", "orca_time_horizon", "si_projection"]


def test_the_options_reach_the_method_and_the_summary():
    cfg = resolve(method="orca", vmax=1.0, robots=2, duration=0.02, method_options={"time_horizon": 0.7})
    res = mj_saferl.run_episode(cfg, out=None)
    assert res.summary["method_options"] == {"si_projection": 0.05, "time_horizon": 0.7}
    assert res.summary["method_info"]["time_horizon"] == 0.7


@dataclasses.dataclass(frozen=True)
class _HoldOptions:
    speed: float = 0.0
    rows: int = 2


class _Hold:
    def __init__(self, setup: MethodSetup):
        self.o = setup.options

    def control(self, t, positions, headings, velocities, active):
        return positions * 0 + self.o.speed


def test_register_method_with_an_options_dataclass():
    register_method("hold-test", _Hold, options=_HoldOptions)
    try:
        cfg = resolve(method="hold-test", method_options={"speed": 1, "rows": 3.0})
        assert cfg.method_options == {"speed": 1.0, "rows": 3}
        with pytest.raises(ConfigError, match=r"method.rows: got 2.5, expected an integer"):
            resolve(method="hold-test", method_options={"rows": 2.5})
        setup = MethodSetup(cfg, "integrator", [[0.0, 0.0]], None, 1.0, 0.1, 0.002, None, None)
        assert make_method("hold-test", setup).o == _HoldOptions(1.0, 3)  # from setup.config's method_options
    finally:
        METHODS.pop("hold-test")
    with pytest.raises(ValueError, match="expected a dataclass"):
        register_method("bad-test", _Hold, options=dict)
    assert build_options("orca", None) == OrcaOptions()


def test_cli_set_method_key_and_config_output(tmp_path):
    cli = [sys.executable, "-m", "mj_saferl", "config", "--method", "cbf", "--set", "vmax=1.0"]
    out = subprocess.run(cli + ["--set", "method.gamma=3.5"], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.rstrip().endswith(
        '[method]\nname = "cbf"\nsi_projection = 0.05\ngamma = 3.5\nclass_k = "linear"\njoint = true\ngain = 1.0'
    )
    bad = subprocess.run(cli + ["--set", "method.gama=3.5"], capture_output=True, text=True)
    assert bad.returncode != 0 and "Traceback" not in bad.stderr
    assert "method.gama: unknown option of method 'cbf' (did you mean 'gamma'?)" in bad.stderr
    old = subprocess.run(cli + ["--set", "cbf_gamma=3.5"], capture_output=True, text=True)
    assert old.returncode == 0 and "gamma = 3.5" in old.stdout
    assert old.stderr.strip() == (
        "mj-saferl: warning: cbf_gamma: a flat key of release 0.1, write method.gamma "
        "instead ([method] table in TOML, --set method.gamma=...); mapped to it"
    )


def test_compare_gives_each_method_the_options_it_declares(tmp_path):
    from mj_saferl.experiments.compare import command_line, compare_tasks, validate

    over = {"method_options": {"gamma": 4.0, "si_projection": 0.1}}
    tasks = compare_tasks(["critic", "orca", "cbf"], ["paper"], [3], ["integrator"], [0], over)
    assert [t.config["method_options"] for t in tasks] == [
        {},
        {"si_projection": 0.1},
        {"gamma": 4.0, "si_projection": 0.1},
    ]
    resolved = resolve(**tasks[2].config).method_options
    assert {k: resolved[k] for k in ("si_projection", "gamma")} == {"si_projection": 0.1, "gamma": 4.0}
    assert resolved == {**CbfOptions().__dict__, "si_projection": 0.1, "gamma": 4.0}  # the rest: defaults
    with pytest.raises(ConfigError, match=r"--set method.time_horizon: no compared method has this option"):
        validate(
            ["critic", "cbf"],
            ["paper"],
            [3],
            ["integrator"],
            [0],
            {"method_options": {"time_horizon": 1.0}},
            tmp_path / "cmp",
        )
    assert "--set method.gamma=4.0 --set method.si_projection=0.1" in command_line(
        ["cbf"], ["paper"], [3], ["integrator"], [0], over, tmp_path
    )
