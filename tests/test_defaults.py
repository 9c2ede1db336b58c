"""The bounded defaults (issue 15 item 5): the built-in robot types run critic-sat with the guard at real limits,
the paper's unbounded critic is kept in the paper-* presets and the campaign modes, and "none" is the explicit
no-limit value of TOML and --set."""

import numpy as np
import pytest

from mj_saferl import resolve, run_episode, to_toml
from mj_saferl.config import NO_LIMIT, PAPER_CONTROLLER, PRESETS, ConfigError, explicit_nones
from mj_saferl.experiments.campaign import MODE_BASE, MODES, UNICYCLE_TURN_RATE_MAX, mode_overrides
from mj_saferl.methods import CRITIC_SAT_DEFAULTS
from mj_saferl.robots import ROBOTS
from mj_saferl.robots.registry import DEFAULT_METHOD, DEFAULT_SPEED_LIMIT, DEFAULT_TURN_RATE_LIMIT


@pytest.mark.parametrize("dyn", ["integrator", "unicycle"])
def test_the_default_episode_is_critic_sat_with_the_guard_at_real_limits(dyn):
    c = resolve(dynamics=dyn)
    assert (c.method, c.vmax, c.guard, c.saturation_aware) == (DEFAULT_METHOD, DEFAULT_SPEED_LIMIT, True, True)
    assert (DEFAULT_METHOD, DEFAULT_SPEED_LIMIT, DEFAULT_TURN_RATE_LIMIT) == ("critic-sat", 1.0, 4.0)
    assert c.turn_rate_max == (DEFAULT_TURN_RATE_LIMIT if dyn == "unicycle" else None)
    for k, v in CRITIC_SAT_DEFAULTS[dyn].items():  # its own gains over the robot type's critic defaults
        assert getattr(c, k) == v, k
    assert c.control_period == 0.002


def test_turn_rate_max_stays_refused_for_integrators():
    with pytest.raises(ConfigError, match="turn_rate_max: given for dynamics 'integrator'"):
        resolve(dynamics="integrator", turn_rate_max=DEFAULT_TURN_RATE_LIMIT)


@pytest.mark.parametrize("dyn", ["integrator", "unicycle"])
def test_the_critic_alone_keeps_its_own_defaults_under_the_limits(dyn):
    c = resolve(dynamics=dyn, method="critic")
    assert (c.vmax, c.guard, c.saturation_aware, c.state_weight, c.rotation_gain) == (1.0, False, False, 1.0, 0.0)
    assert c.alpha == 10.0 and c.learning == "extrapolated"
    assert c.weight_init_std == (0.1 if dyn == "unicycle" else 0.0)


@pytest.mark.parametrize("dyn", ["integrator", "unicycle"])
def test_paper_presets_state_the_unbounded_critic(dyn):
    name = f"paper-{dyn}"
    for k in ("method", "vmax", "turn_rate_max", "guard"):
        assert k in PRESETS[name], k  # stated, not inherited from the (bounded) defaults
    c = resolve(preset=name)
    assert (c.method, c.vmax, c.turn_rate_max, c.guard, c.saturation_aware) == ("critic", None, None, False, False)
    assert (c.alpha, c.learning) == (0.001, "paper")


def test_none_is_the_explicit_no_limit():
    c = resolve(dynamics="unicycle", method="critic", vmax=NO_LIMIT, turn_rate_max=NO_LIMIT)
    assert (c.vmax, c.turn_rate_max) == (None, None)
    assert explicit_nones(c) == {"vmax": NO_LIMIT, "turn_rate_max": NO_LIMIT}
    with pytest.raises(ConfigError, match=r"vmax: got 'None', expected a number or \"none\""):
        resolve(vmax="None")  # only the lower-case word
    with pytest.raises(ConfigError, match=r"alpha: got 'none', expected a number$"):
        resolve(alpha="none")  # not an optional field
    with pytest.raises(ConfigError, match="vmax: got None with method 'critic-sat'"):
        resolve(vmax=NO_LIMIT)  # critic-sat needs its bound


@pytest.mark.parametrize(
    "kw",
    [
        {"dynamics": "unicycle", "method": "critic", "vmax": NO_LIMIT, "turn_rate_max": NO_LIMIT},
        {"dynamics": "integrator", "method": "critic", "vmax": NO_LIMIT},
        {"dynamics": "unicycle", "method": "critic", "turn_rate_max": NO_LIMIT},
        {"preset": "paper-unicycle"},
        {"dynamics": "unicycle"},
        {"dynamics": "integrator", "method": "critic-sat", "repulsion_radius": NO_LIMIT},
    ],
)
def test_to_toml_round_trips_an_explicit_none(tmp_path, kw):
    c = resolve(**kw)
    text = to_toml(c)
    for k in explicit_nones(c):
        assert f'{k} = "none"' in text.splitlines()
    path = tmp_path / "config.toml"
    path.write_text(text)
    assert resolve(file=path) == c


def test_the_cli_sets_no_limit(capsys):
    from mj_saferl.cli import main

    assert main(["config", "--dynamics", "unicycle", "--method", "critic", "--set", "vmax=none"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert 'vmax = "none"' in lines and "turn_rate_max = 4.0" in lines


@pytest.mark.parametrize("dyn", ["integrator", "unicycle"])
@pytest.mark.parametrize("mode", sorted(MODES))
def test_campaign_modes_start_from_the_unbounded_critic(dyn, mode):
    c = resolve(dynamics=dyn, robots=10, **mode_overrides(mode, dyn))
    assert MODE_BASE is PAPER_CONTROLLER
    want = {
        "paper": ("critic", None, None, False),
        "vmax": ("critic", 2.0, UNICYCLE_TURN_RATE_MAX, False),
        "guard": ("critic", 2.0, UNICYCLE_TURN_RATE_MAX, True),
        "sat": ("critic-sat", 2.0, UNICYCLE_TURN_RATE_MAX, True),
    }[mode]
    if dyn == "integrator":
        want = (want[0], want[1], None, want[3])
    assert (c.method, c.vmax, c.turn_rate_max, c.guard) == want
    if mode != "sat":  # the critic's own defaults, not critic-sat's
        assert (c.saturation_aware, c.alpha) == (False, 10.0)


def test_campaign_settings_beat_the_mode_base_not_the_mode():
    over = mode_overrides("paper", "unicycle", given={"vmax", "method"})
    assert "vmax" not in over and "method" not in over and over["turn_rate_max"] == NO_LIMIT
    over = mode_overrides("guard", "integrator", given={"vmax", "guard"})
    assert (over["vmax"], over["guard"], over["method"]) == (2.0, True, "critic")


def test_only_the_built_in_types_default_to_critic_sat():
    for name in ("integrator", "unicycle"):
        assert ROBOTS[name].defaults["method"] == DEFAULT_METHOD
        assert ROBOTS[name].defaults["vmax"] == DEFAULT_SPEED_LIMIT
    assert ROBOTS["unicycle"].defaults["turn_rate_max"] == DEFAULT_TURN_RATE_LIMIT
    assert "turn_rate_max" not in ROBOTS["integrator"].defaults


@pytest.mark.parametrize("dyn", ["integrator", "unicycle"])
def test_default_commands_stay_within_the_limits(dyn):
    c = resolve(dynamics=dyn, seed=1, duration=3.0)
    log = run_episode(c, progress=False).log
    u = log["controls"].astype(float)
    tol = 1e-6  # the log keeps float32
    if dyn == "integrator":
        assert np.linalg.norm(u, axis=2).max() <= DEFAULT_SPEED_LIMIT + tol
    else:
        assert np.abs(u[..., 0]).max() <= DEFAULT_SPEED_LIMIT + tol
        assert np.abs(u[..., 1]).max() <= DEFAULT_TURN_RATE_LIMIT + tol
    assert np.abs(u).max() > 0.5  # they move
