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
    "paper-integrator-0": "0ef056b0277b8238",
    "paper-integrator-1": "70db29c0f3d0f434",
    "paper-integrator-2": "9ddc459c165f8113",
    "paper-unicycle-0": "45e46425bf646980",
    "paper-unicycle-1": "d31c97c38aff91b8",
    "paper-unicycle-2": "962ee67536db3dc0",
    "antipodal-integrator-0": "a73b041070490ed6",
    "antipodal-integrator-1": "01ca78176c8166d7",
    "antipodal-integrator-2": "5f757d57bff647fb",
    "antipodal-unicycle-0": "a45af9741e2ecbdc",
    "antipodal-unicycle-1": "48a68e5a02ec803a",
    "antipodal-unicycle-2": "f32b5cbac85f238d",
    "head-on-integrator-0": "dd5abc95373c2e15",
    "head-on-integrator-1": "1988d05eaed92b20",
    "head-on-integrator-2": "e21fd422bec917db",
    "head-on-unicycle-0": "66fb92eecc2ec83a",
    "head-on-unicycle-1": "955193f8defafed1",
    "head-on-unicycle-2": "58513e6cf01c805a",
    "crossing-integrator-0": "cf5a4a7c4bd0f86a",
    "crossing-integrator-1": "94eb7bd71ac458b3",
    "crossing-integrator-2": "519a897f5011a8e0",
    "crossing-unicycle-0": "5bbd06bcd938a23b",
    "crossing-unicycle-1": "f7999448768b7ec2",
    "crossing-unicycle-2": "ceb90f9fb3a47b9b",
    "dense-random-integrator-0": "b6f7b2b1c9f254fc",
    "dense-random-integrator-1": "48473bdf0baa4d61",
    "dense-random-integrator-2": "6eb52cb9b2c03f57",
    "dense-random-unicycle-0": "53ddedbc7e5604ec",
    "dense-random-unicycle-1": "1ae92e7a008474cb",
    "dense-random-unicycle-2": "5eb1caa8ce32397b",
    # the obstacle scenarios, recorded when they were added
    "blocks-integrator-0": "65125ac61aece31c",
    "blocks-integrator-1": "3e51a853a6e9a055",
    "blocks-integrator-2": "3931ce47f30bda11",
    "blocks-unicycle-0": "e2791d0e4b449c2c",
    "blocks-unicycle-1": "f4b826d49da276bd",
    "blocks-unicycle-2": "dc0710fd0ded9349",
    "corridor-integrator-0": "39a133c6d402708e",
    "corridor-integrator-1": "ff61cc83a9c21951",
    "corridor-integrator-2": "ca7a81309ebb6720",
    "corridor-unicycle-0": "45cc4188e59cf0ae",
    "corridor-unicycle-1": "c9ca848b4889ee2a",
    "corridor-unicycle-2": "75285e1bfc4d090e",
    "doorway-integrator-0": "caf368df9b092310",
    "doorway-integrator-1": "9dbeedce6b648832",
    "doorway-integrator-2": "981036bd50f417c9",
    "doorway-unicycle-0": "3918d069f829a8e8",
    "doorway-unicycle-1": "6860ab2c21864772",
    "doorway-unicycle-2": "65093f15d66a2032",
    "warehouse-integrator-0": "ade0894395612665",
    "warehouse-integrator-1": "fb72d70143e60881",
    "warehouse-integrator-2": "df20088e1684699e",
    "warehouse-unicycle-0": "68ad24604ce2e5c1",
    "warehouse-unicycle-1": "c256d0544e63c997",
    "warehouse-unicycle-2": "31f681022c567b19",
    # the Robotarium's home swap, recorded when it was added
    "robotarium-swap-integrator-0": "a43eb3dca82e74c0",
    "robotarium-swap-integrator-1": "5877ffb69c9fbf78",
    "robotarium-swap-integrator-2": "4e3aacf6077b5a6a",
    "robotarium-swap-unicycle-0": "c8a3cb1849ae6a6b",
    "robotarium-swap-unicycle-1": "b50644b1c0f1724d",
    "robotarium-swap-unicycle-2": "70cf262a13cf1115",
}


def _digest(ep):
    h = hashlib.sha256()
    for a in (ep.starts, ep.goals, ep.headings, ep.goal_headings, ep.W0):
        h.update(b"none" if a is None else np.ascontiguousarray(a).tobytes())
    return h.hexdigest()[:16]


@pytest.mark.parametrize("key", sorted(RECORDED))
def test_seeded_layouts_are_those_recorded(key):
    scen, dyn, seed = key.rsplit("-", 2)
    cfg = mj_saferl.resolve(scenario=scen, dynamics=dyn, robots=7, seed=int(seed))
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
