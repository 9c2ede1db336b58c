"""The scenario registry: every registered layout (parametrised over the registry) compiles, steps and keeps
its seeded layouts; a layout function from outside the package runs in campaign and compare workers."""

import hashlib
import textwrap

import numpy as np
import pytest

import mj_saferl
from mj_saferl.config import ConfigError
from mj_saferl.scenarios import SCENARIOS, make_episode

# sha256[:16] of (starts, goals, headings, goal_headings, W0) for N = 7, recorded before the layouts became
# registered functions (commit b12f445's if/elif generators): a change here changes the "same" seeded episodes
RECORDED = {
    "paper-integrator-0": "f8619c5a08497295",
    "paper-integrator-1": "e4908f395a0a67de",
    "paper-integrator-2": "f5cfef4e65358ce4",
    "paper-unicycle-0": "92575b70fa951c36",
    "paper-unicycle-1": "4d398a4567b3a4e3",
    "paper-unicycle-2": "cfcc13cb29058d54",
    "antipodal-integrator-0": "c71f175ad9eb0d0a",
    "antipodal-integrator-1": "2139e7911a3e9928",
    "antipodal-integrator-2": "d70f4b437d7f9c4a",
    "antipodal-unicycle-0": "4c80b89d6f14c5b7",
    "antipodal-unicycle-1": "970e42e9645b0744",
    "antipodal-unicycle-2": "7a6323416e22030e",
    "head-on-integrator-0": "9a1ac59a7de2baca",
    "head-on-integrator-1": "9fb7e0264e5db7d9",
    "head-on-integrator-2": "984cc510900a9d33",
    "head-on-unicycle-0": "07d84be0c7698351",
    "head-on-unicycle-1": "3118612a8cb04400",
    "head-on-unicycle-2": "bee39e8687a297f6",
    "crossing-integrator-0": "ce37ebbbd9ce481a",
    "crossing-integrator-1": "c839c9419fb806f1",
    "crossing-integrator-2": "ce12bf93f7add788",
    "crossing-unicycle-0": "9c805549334baad2",
    "crossing-unicycle-1": "fd078cee0c15f34a",
    "crossing-unicycle-2": "86e27ba72a6d4f54",
    "dense-random-integrator-0": "bd9afb5766e5efb8",
    "dense-random-integrator-1": "30df8df09bc36cca",
    "dense-random-integrator-2": "c1b8df9e4082343a",
    "dense-random-unicycle-0": "7e98a07d9ce728bd",
    "dense-random-unicycle-1": "7c9669cac87b04ea",
    "dense-random-unicycle-2": "cc82904e0b830ea6",
    # the obstacle scenarios, recorded when they were added
    "blocks-integrator-0": "13744d27ae2bd6ab",
    "blocks-integrator-1": "a2e01f13027817b2",
    "blocks-integrator-2": "2dc080093dcd2005",
    "blocks-unicycle-0": "2b02ed040fc21c28",
    "blocks-unicycle-1": "8c0b4c65a7458fa4",
    "blocks-unicycle-2": "396d1a219496f939",
    "corridor-integrator-0": "89187d4842f32aff",
    "corridor-integrator-1": "475323c7e67fc713",
    "corridor-integrator-2": "b456aa371d581d97",
    "corridor-unicycle-0": "c04c3a3308c45765",
    "corridor-unicycle-1": "3c3dec63375738e1",
    "corridor-unicycle-2": "cc99b1eed7c545df",
    "doorway-integrator-0": "00b69d3182d81628",
    "doorway-integrator-1": "87d7cc2544b83396",
    "doorway-integrator-2": "e257008d8817e6cd",
    "doorway-unicycle-0": "e1ba58ff6343e47d",
    "doorway-unicycle-1": "947962cc772350ca",
    "doorway-unicycle-2": "00f838a9ab8935e8",
    "warehouse-integrator-0": "e3bd0468961cf767",
    "warehouse-integrator-1": "0255148c2ebd1937",
    "warehouse-integrator-2": "a7093dc07fbfb37a",
    "warehouse-unicycle-0": "e5ec8acf6398f8ee",
    "warehouse-unicycle-1": "a9ed677183216f49",
    "warehouse-unicycle-2": "1734e1a941da14f6",
    # the Robotarium's home swap, recorded when it was added
    "robotarium-swap-integrator-0": "0fd913ec082c0d39",
    "robotarium-swap-integrator-1": "c70d67b2d779a871",
    "robotarium-swap-integrator-2": "02c361ea54175a40",
    "robotarium-swap-unicycle-0": "f9a58ed91b6d0a57",
    "robotarium-swap-unicycle-1": "51210a087eb9e229",
    "robotarium-swap-unicycle-2": "ba3e48e13f63ab63",
}


def _digest(ep):
    """Of the layout rounded to 1e-10: numpy's trigonometric functions differ in the last bit between CPUs
    (its SIMD paths: the unicycle headings' digests recorded on an AVX-512 machine failed on an AVX2 one)."""
    h = hashlib.sha256()
    for a in (ep.starts, ep.goals, ep.headings, ep.goal_headings, ep.W0):
        h.update(b"none" if a is None else np.ascontiguousarray(np.round(np.asarray(a, dtype=float), 10)).tobytes())
    return h.hexdigest()[:16]


@pytest.mark.parametrize("key", sorted(RECORDED))
def test_seeded_layouts_are_those_recorded(key):
    scen, dyn, seed = key.rsplit("-", 2)
    # the critic's W^(0) (unicycle: N(0, 0.1^2)) as recorded; critic-sat, the default, starts from its own optimum
    cfg = mj_saferl.resolve(scenario=scen, dynamics=dyn, robots=7, seed=int(seed), method="critic")
    assert _digest(make_episode(cfg, 3 if dyn == "integrator" else 10)) == RECORDED[key]


def test_every_built_in_scenario_is_recorded():
    assert {k.rsplit("-", 2)[0] for k in RECORDED} == set(SCENARIOS)


@pytest.mark.parametrize("scenario", sorted(SCENARIOS))
def test_every_registered_scenario_compiles_and_steps(scenario):
    # at a physical speed (vmax = 1 m/s): the unbounded (21) jumps through the walls of the obstacle scenarios
    res = mj_saferl.run_episode(mj_saferl.resolve(scenario=scenario, robots=4, duration=0.1, seed=3, vmax=1.0))
    s = res.summary
    assert s["steps"] == 50 and s["mujoco_warnings"] == {k: 0 for k in s["mujoco_warnings"]}
    assert s["scenario"] == scenario and s["scenario_version"] == SCENARIOS[scenario].version


def test_a_changed_generator_version_is_refused(tmp_path):
    cfg = mj_saferl.resolve(scenario="antipodal", robots=4)
    assert cfg.scenario_version == SCENARIOS["antipodal"].version
    f = tmp_path / "config.toml"
    f.write_text(mj_saferl.to_toml(cfg).replace("scenario_version = 1", "scenario_version = 0"))
    with pytest.raises(ConfigError, match=r"scenario_version: got 0 for scenario 'antipodal', expected 1"):
        mj_saferl.resolve(file=f)


RING = '''
import numpy as np

def ring(cfg, rng):
    """a user's layout: goals on a circle of 3 R per robot, each start a quarter turn behind its goal"""
    n = cfg.robots
    rho = max(4.0, 0.6 * n * cfg.detection_radius)
    a = 2 * np.pi * np.arange(n) / n
    goals = rho * np.column_stack([np.cos(a), np.sin(a)])
    starts = rho * np.column_stack([np.cos(a - 0.5), np.sin(a - 0.5)]) + rng.uniform(-0.05, 0.05, (n, 2))
    return starts, goals, None

ring.version = 3
'''


def test_scenario_by_import_path_in_campaign_and_compare(tmp_path, monkeypatch):
    (tmp_path / "userscen.py").write_text(textwrap.dedent(RING))
    monkeypatch.syspath_prepend(str(tmp_path))
    cfg = mj_saferl.resolve(scenario="userscen:ring", robots=5, seed=1)
    assert cfg.scenario_version == 3
    ep = make_episode(cfg, 3)
    assert ep.goals.shape == (5, 2)
    from mj_saferl.experiments.campaign import run_campaign
    from mj_saferl.experiments.compare import run_compare

    tasks = [
        {"id": f"s{s}", "cell": "ring", "robots": 5, "seed": s, "duration": 0.2, "scenario": "userscen:ring"}
        for s in range(2)
    ]
    camp = run_campaign(tasks, tmp_path / "camp", workers=2, progress=False)  # spawn workers
    assert [r["error"] for r in camp.rows] == ["", ""]
    res, _ = run_compare(
        ["critic"],
        ["userscen:ring"],
        [4],
        ["integrator"],
        seeds=2,
        overrides={"duration": 0.2},
        out=tmp_path / "cmp",
        workers=2,
        progress=False,
    )
    assert [(r["error"], r["scenario"]) for r in res.rows] == [("", "userscen:ring")] * 2


def test_unknown_scenarios_say_what_was_expected():
    with pytest.raises(ConfigError, match=r"did you mean 'crossing'"):
        mj_saferl.resolve(scenario="crosing")
    with pytest.raises(ConfigError, match=r"scenario: got 'nopkg_x:ring', could not import module 'nopkg_x'"):
        mj_saferl.resolve(scenario="nopkg_x:ring")


def test_obstacle_scenarios_declare_the_roadmap_unless_given(tmp_path):
    from mj_saferl.scenarios.obstacle_common import OBSTACLE_DEFAULTS

    for scen in ("blocks", "corridor", "doorway", "warehouse"):
        for method in ("critic-sat", "orca"):
            cfg = mj_saferl.resolve(scenario=scen, method=method, vmax=1.0)
            assert (
                (cfg.waypoints, cfg.obstacle_detection_radius) == ("roadmap", 0.3) == tuple(OBSTACLE_DEFAULTS.values())
            )
    cfg = mj_saferl.resolve(scenario="doorway", waypoints="none", obstacle_detection_radius=0.5)
    assert (cfg.waypoints, cfg.obstacle_detection_radius) == ("none", 0.5)  # an explicit value wins
    f = tmp_path / "c.toml"
    f.write_text('scenario = "corridor"\nwaypoints = "none"\n')
    assert mj_saferl.resolve(file=f).waypoints == "none"  # so does a file's
    for scen in ("paper", "antipodal", "crossing", "dense-random"):  # the free scenarios declare nothing
        cfg = mj_saferl.resolve(scenario=scen)
        assert (cfg.waypoints, cfg.obstacle_detection_radius) == ("none", None)


def test_a_scenario_default_that_is_not_a_config_field_is_refused(tmp_path, monkeypatch):
    (tmp_path / "badscen.py").write_text(
        "def layout(cfg, rng):\n    raise AssertionError\n\nlayout.defaults = {'waypointz': 'roadmap'}\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(ConfigError, match=r"scenario 'badscen:layout': its default 'waypointz' is not a Config field"):
        mj_saferl.resolve(scenario="badscen:layout")
