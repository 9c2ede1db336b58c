"""Config resolution, TOML round trip, and each bad input rejected with a one-line error."""

import numpy as np
import pytest

from mj_saferl.scenarios import SCENARIOS, layout_radius, make_episode
from mj_saferl.config import ConfigError, resolve, to_toml


def test_defaults_and_presets():
    c = resolve()
    assert (c.dynamics, c.robots, c.detection_radius, c.safety_distance) == ("integrator", 10, 1.0, 0.1)
    u = resolve(
        dynamics="unicycle", method="critic"
    )  # the critic's unicycle defaults (critic-sat: W^(0) = its optimum)
    assert u.F == 0.1 and u.weight_init_std == 0.1
    p = resolve(preset="paper-integrator")
    assert (p.alpha, p.F, p.weight_init_std) == (0.001, 0.0, 0.0)
    pu = resolve(preset="paper-unicycle")
    assert (pu.dynamics, pu.alpha, pu.F) == ("unicycle", 0.001, 0.1)


def test_toml_round_trip(tmp_path):
    c = resolve(
        dynamics="unicycle",
        robots=4,
        seed=3,
        goals=[[3, 0], [0, 3], [-3, 0], [0, -3]],
        starts=[[0, 0], [1, 0], [0, 1], [1, 1]],
        headings=[0, 1, 2, 3],
    )
    f = tmp_path / "c.toml"
    f.write_text(to_toml(c))
    assert resolve(file=f) == c


def test_episode_generation_is_seeded():
    c = resolve(dynamics="unicycle", seed=5)
    a, b = make_episode(c, 10), make_episode(c, 10)
    np.testing.assert_array_equal(a.starts, b.starts)
    np.testing.assert_array_equal(a.W0, b.W0)
    d = np.linalg.norm(a.starts[:, None] - a.starts[None], axis=-1) + np.eye(10) * 9
    assert d.min() > c.start_separation
    np.testing.assert_allclose(np.linalg.norm(a.goals, axis=1), layout_radius(c))
    assert not np.array_equal(make_episode(resolve(dynamics="unicycle", seed=6), 10).starts, a.starts)


BAD = [
    (dict(detection_radius=0.1, safety_distance=0.1), r"detection_radius: got R = 0.1 .* expected R > r > 0"),
    (dict(safety_distance=0.0), r"safety_distance: got 0.0, expected > 0"),
    (dict(safety_distance=-1.0), r"safety_distance: got -1.0"),
    (dict(alpha=float("nan")), r"alpha: got nan, expected a finite number"),
    (dict(timestep=float("inf")), r"timestep: got inf, expected a finite number"),
    (dict(timestep=0.0), r"timestep: got 0.0, expected > 0"),
    (dict(timestep=0.002, control_period=0.003), r"control_period: got 0.003 .* whole multiple"),
    (dict(robots=0), r"robots: got 0, expected >= 1"),
    (dict(robots=2.5), r"robots: got 2.5, expected an integer"),
    (
        dict(robots=3, starts=[[0, 0], [0.05, 0], [2, 2]]),
        r"starts: robots 0 and 1 start 0.05 apart, expected > safety_distance r = 0.1 \(Assumption 2.1\)",
    ),
    (
        dict(robots=2, goals=[[0, 0], [0.8, 0]], strict_assumptions=True),
        r"goals: robots 0 and 1 have goals 0.8 apart, expected > detection_radius R = 1 \(Assumption 2.4\)",
    ),
    (dict(robots=40, goal_circle_radius=4.0, strict_assumptions=True), r"goals: robots .*\(Assumption 2.4\)"),
    (dict(robots=3, starts=[[0, 0], [1, 1]]), r"starts: got shape \(2, 2\), expected \(3, 2\) for robots = 3"),
    (dict(robots=2, goals=[[0, 0], [5, "a"]]), r"goals: got .* expected a list of numbers"),
    (dict(robots=2, goals=[[0, 0], [5, float("nan")]]), r"goals: contains a non-finite number"),
    (dict(headings=[0.0] * 10), r"headings: given for dynamics 'integrator'"),
    (dict(heading_mode="north"), r"heading_mode: got 'north'"),
    (dict(stabiliser="yes"), r"stabiliser: got 'yes', expected true or false"),
]


@pytest.mark.parametrize("kw,msg", BAD, ids=[m.split(":")[0] + str(i) for i, (_, m) in enumerate(BAD)])
def test_bad_input_rejected(kw, msg):
    with pytest.raises(ConfigError, match=msg) as e:
        resolve(**kw)
    assert "\n" not in str(e.value)


def test_unknown_keys_did_you_mean(tmp_path):
    with pytest.raises(ConfigError, match=r"unknown key 'detection_raduis' \(did you mean 'detection_radius'\?\)"):
        resolve(detection_raduis=2.0)
    f = tmp_path / "c.toml"
    f.write_text("robots = 10\nalpah = 0.1\n")
    with pytest.raises(ConfigError, match=r"config .*c.toml: unknown key 'alpah' \(did you mean 'alpha'\?\)"):
        resolve(file=f)
    with pytest.raises(ConfigError, match=r"dynamics: got 'unicyle' \(did you mean 'unicycle'\?\)"):
        resolve(dynamics="unicyle")
    with pytest.raises(ConfigError, match=r"preset: got 'paper'"):
        resolve(preset="paper")


def test_malformed_toml_names_line(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text("robots = 10\nalpha = = 3\n")
    with pytest.raises(ConfigError, match=r"malformed TOML: .*line 2"):
        resolve(file=f)
    with pytest.raises(ConfigError, match=r"cannot read"):
        resolve(file=tmp_path / "missing.toml")


# published layouts whose goals lie within R (they run with the AssumptionWarning; tested in their own files)
GOALS_WITHIN_R = {"robotarium-swap"}  # tests/test_robotarium_swap.py


@pytest.mark.parametrize("scenario", sorted(set(SCENARIOS) - GOALS_WITHIN_R))
@pytest.mark.parametrize("n", [2, 10, 51])
def test_scenario_layouts_satisfy_assumptions(scenario, n):
    c = resolve(scenario=scenario, robots=n, seed=1)
    e = make_episode(c, 3)
    assert e.starts.shape == e.goals.shape == (n, 2)
    off = np.eye(n, dtype=bool)
    ds = np.linalg.norm(e.starts[:, None] - e.starts[None], axis=-1)
    dg = np.linalg.norm(e.goals[:, None] - e.goals[None], axis=-1)
    assert ds[~off].min() > c.safety_distance  # Assumption 2.1
    assert dg[~off].min() > c.detection_radius  # Assumption 2.4
    if scenario == "antipodal":
        np.testing.assert_allclose(np.linalg.norm(e.goals + e.starts, axis=1), 0, atol=0.3)


def test_unknown_scenario():
    with pytest.raises(ConfigError, match=r"scenario: got 'crosing' \(did you mean 'crossing'\?\)"):
        resolve(scenario="crosing")


def test_example_scenario_file_resolves():
    from pathlib import Path

    c = resolve(file=Path(__file__).parents[1] / "examples" / "scenario.toml")
    assert (c.dynamics, c.robots, c.scenario, c.guard) == ("unicycle", 4, "paper", False)
    assert np.asarray(c.starts).shape == (4, 2)


def test_optional_number_rejects_a_string():
    # (but "none", the explicit no-limit value of TOML and --set: tests/test_defaults.py)
    with pytest.raises(ConfigError, match=r"vmax: got 'fast', expected a number or \"none\""):
        resolve(vmax="fast")


def test_goals_closer_than_R_warn_once_and_run(capsys):
    """Assumption 2.4 is a condition of the convergence proof, not of safety: by default a warning."""
    import warnings

    from mj_saferl import cli, run_episode
    from mj_saferl.config import AssumptionWarning

    shared = dict(robots=2, goals=[[0.0, 0.0], [0.0, 0.0]], starts=[[-1.0, 0.0], [1.0, 0.0]], duration=0.2)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        cfg = resolve(**shared)  # shared goals, as in crowd examples
    msgs = [str(w.message) for w in caught if issubclass(w.category, AssumptionWarning)]
    assert (
        len(msgs) == 1
        and "robots 0 and 1 have goals 0 apart" in msgs[0]
        and "convergence guarantee does not apply" in msgs[0]
    )
    res = run_episode(cfg)
    assert res.summary["collision_free"] and res.summary["min_distance"] > cfg.safety_distance
    with pytest.raises(ConfigError, match=r"Assumption 2.4"):
        resolve(**shared, strict_assumptions=True)
    with pytest.raises(ConfigError, match=r"Assumption 2.1"), warnings.catch_warnings():
        warnings.simplefilter("ignore", AssumptionWarning)
        resolve(**{**shared, "starts": [[0.0, 0.5], [0.05, 0.5]]})  # starts within r are still refused
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        assert cli.main(["config", "--set", "goals=[[0, 0], [0.5, 0]]", "--robots", "2"]) == 0
    err = capsys.readouterr().err
    assert err.count("mj-saferl: warning: goals: robots 0 and 1 have goals 0.5 apart") == 1 and "\n" == err[-1]
    assert "Traceback" not in err and err.count("\n") == 1
