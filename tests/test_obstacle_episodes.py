"""Obstacles in episodes: refused overlaps, the critic stops before a wall, the guard at vmax, the audit
sees a tunnel the samples miss, ORCA and CBF keep out of a corridor's walls, every obstacle scenario runs."""

import json

import numpy as np
import pytest

import mj_saferl
from mj_saferl.config import PAPER_CONTROLLER, ConfigError
from mj_saferl.scenarios import episode_obstacles, make_episode
from mj_saferl.core.obstacles import distance

WALL = [{"kind": "segment", "a": [0.0, -2.0], "b": [0.0, 2.0]}]


def test_an_obstacle_over_a_start_or_goal_is_refused_with_one_line():
    with pytest.raises(
        ConfigError,
        match=r"obstacles: the disc #0 comes -0\.15 m from the start of robot 0 .* "
        r"expected > its safety distance r_o = 0\.1 \(Assumption 2\.1",
    ):
        mj_saferl.resolve(
            robots=2,
            starts=[[0, 0], [3, 3]],
            goals=[[5, 0], [-5, 0]],
            obstacles=[{"kind": "disc", "centre": [0.05, 0], "radius": 0.2}],
        )
    with pytest.raises(ConfigError, match=r"from the goal of robot 1 .*Assumption 2\.4 extended"):
        mj_saferl.resolve(
            robots=2,
            starts=[[0, 0], [3, 3]],
            goals=[[5, 0], [-5, 0]],
            obstacles=[{"kind": "box", "centre": [-5, 0.3], "half_sizes": [0.5, 0.25]}],
        )
    with pytest.raises(ConfigError, match=r"obstacles\[0\]\.kind: got 'wall'"):
        mj_saferl.resolve(obstacles=[{"kind": "wall"}])


def test_obstacles_round_trip_through_toml(tmp_path):
    cfg = mj_saferl.resolve(
        robots=2,
        starts=[[-3, 0], [3, 3]],
        goals=[[5, 0], [-5, 0]],
        arena=[8.0, 8.0],
        obstacles=[
            {"kind": "box", "centre": [0, -1], "half_sizes": [0.5, 0.25], "yaw": 0.3},
            {"kind": "disc", "centre": [1, 1], "radius": 0.2, "safety_distance": 0.2},
        ],
    )
    f = tmp_path / "c.toml"
    f.write_text(mj_saferl.to_toml(cfg))
    assert mj_saferl.resolve(file=f) == cfg
    assert len(episode_obstacles(cfg)) == 2 + 4  # two obstacles and the arena's four walls


def test_the_critic_stops_before_a_wall_unbounded_and_under_the_guard():
    # potential-optimal: (21) with W* and (10) on the surface distance, no speed limit, 2 ms steps
    # the learned critic (default law) without limits needs finer steps than 2 ms near the barrier: at 0.5 ms it
    # stops 0.26 m in front (at 2 ms one step jumps it within r_o; see docs/obstacles.md)
    for kw in (
        dict(method="potential-optimal"),
        dict(method="critic+guard", vmax=1.0),
        dict(method="critic", timestep=0.0005, control_period=0.0005),
    ):
        cfg = mj_saferl.resolve(robots=1, starts=[[-2, 0]], goals=[[2, 0]], obstacles=WALL, duration=10, **kw)
        s = mj_saferl.run_episode(cfg).summary
        assert s["obstacle_violations"] == 0 and s["obstacle_contacts"] == 0 and s["collision_free"], kw
        assert s["min_obstacle_swept_distance"] > 0.1, kw  # outside r_o = r for the whole run
        assert s["final_max_goal_distance"] > 2.0, kw  # stopped in front of the wall (a local minimum)


def test_the_audit_sees_a_tunnel_through_a_thin_wall_that_the_samples_miss():
    # the paper's learning law without limits: its weights grow against the wall (the stabiliser pushes while
    # the robot cannot converge) until one 2 ms step jumps it through
    cfg = mj_saferl.resolve(
        robots=1,
        starts=[[-2, 0]],
        goals=[[2, 0]],
        obstacles=WALL,
        duration=10,
        stop_on_violation=False,
        learning="paper",
        **PAPER_CONTROLLER,  # the critic, no limit, no guard (the default is the bounded, guarded critic-sat)
    )
    res = mj_saferl.run_episode(cfg)
    s = res.summary
    assert s["obstacle_violations"] >= 1 and not s["collision_free"]
    assert s["min_obstacle_swept_distance"] < 0 < s["min_obstacle_distance"]  # crossed between samples
    x = res.log["positions"][:, 0, 0]
    assert x[0] < 0 < x[-1]  # it is on the other side
    d = distance(mj_saferl.core.obstacles.parse(WALL)[0], res.log["positions"][:, 0])
    assert np.all(d > 0.1)  # every logged sample is outside r_o: a per-sample check sees nothing


@pytest.mark.parametrize("method", ["orca", "cbf"])
@pytest.mark.parametrize("dynamics", ["integrator", "unicycle"])
def test_orca_and_cbf_keep_out_of_a_corridor(method, dynamics):
    extra = {"turn_rate_max": 4.0} if dynamics == "unicycle" else {}
    cfg = mj_saferl.resolve(
        dynamics=dynamics,
        scenario="corridor",
        robots=4,
        method=method,
        vmax=1.0,
        duration=30,
        control_period=0.01,
        end_when_reached=True,
        **extra,
    )
    s = mj_saferl.run_episode(cfg).summary
    assert s["obstacles"] == 2 and s["obstacle_violations"] == 0 and s["obstacle_contacts"] == 0
    assert s["collision_free"] and s["reached"] == 4


@pytest.mark.parametrize("scenario", ["blocks", "corridor", "doorway", "warehouse"])
def test_every_obstacle_scenario_compiles_steps_and_keeps_its_assumptions(scenario, tmp_path):
    cfg = mj_saferl.resolve(scenario=scenario, robots=10, duration=0.5, method="critic+guard", vmax=1.0)
    ep = make_episode(cfg, 3)
    obs = episode_obstacles(cfg)
    assert obs
    for o in obs:  # starts and goals clear of every obstacle by more than r_o
        assert np.min(distance(o, ep.starts)) > 0.1 and np.min(distance(o, ep.goals)) > 0.1
    res = mj_saferl.run_episode(cfg, out=tmp_path / "run")
    s = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert s["obstacles"] == len(obs) and s["collision_free"] and s["mujoco_warnings"]["BADQACC"] == 0
    assert (tmp_path / "run" / "model.xml").read_text().count('name="obstacle') >= len(obs)
    assert res.summary["status"] == "completed"


def test_a_unicycle_sliding_along_a_wall_turns_off_it_instead_of_stalling():
    # critic-sat unicycle 0.15 m beside a wall (R_o = 0.3 m), its goal beyond the wall's end, heading tilted 0.05 rad
    # into the wall: tilt x barrier gradient cancels the goal's pull unless the roundabout turns it off the wall
    # (rotation_gain 0: no turn of any kind; a single robot has no neighbours for the robot-robot roundabout)
    kw = dict(dynamics="unicycle", robots=1, method="critic-sat", vmax=1.0, turn_rate_max=4.0, duration=20)
    kw.update(starts=[[1.5, -0.56]], headings=[np.pi - 0.05], goals=[[-3.5, -0.53]], control_period=0.01)
    wall = [{"kind": "segment", "a": [-2.0, -0.41], "b": [2.0, -0.41]}]
    got = {}
    for k in (2.0, 0.0):
        cfg = mj_saferl.resolve(obstacles=wall, obstacle_detection_radius=0.3, rotation_gain=k, **kw)
        s = mj_saferl.run_episode(cfg).summary
        assert s["violations"] == 0 and s["obstacle_contacts"] == 0 and s["collision_free"], k
        got[k] = s
    assert got[2.0]["reached"] == 1 and got[2.0]["sim_seconds"] < 8.0
    assert got[0.0]["reached"] == 0 and got[0.0]["final_max_goal_distance"] > 2.5  # stalled beside the wall


def test_integrator_roundabout_takes_each_robots_goal_side_at_a_gap():
    # critic-sat integrator through a doorway's gap, once past its lower end and once (the mirror image) past its
    # upper end: with one common sense of the gyroscopic term the two differ (it pushes one of them back round
    # the end: doorway seeds 100-109 left one robot there in every episode); with the sense of the goal's side at
    # obstacles (kernel.obstacle_sense2) the trajectories are mirror images
    walls = [
        {"kind": "segment", "a": [0.0, 0.41], "b": [0.0, 6.0]},
        {"kind": "segment", "a": [0.0, -6.0], "b": [0.0, -0.41]},
    ]
    kw = dict(robots=1, method="critic-sat", vmax=1.0, duration=12, control_period=0.01, end_when_reached=True)
    paths = {}
    for sy in (1.0, -1.0):
        cfg = mj_saferl.resolve(obstacles=walls, starts=[[-2.0, -sy]], goals=[[3.6, -1.575 * sy]], **kw)
        assert (cfg.waypoints, cfg.obstacle_detection_radius) == ("none", None)  # explicit obstacles: no defaults
        cfg = mj_saferl.resolve(
            obstacles=walls,
            starts=[[-2.0, -sy]],
            goals=[[3.6, -1.575 * sy]],
            **kw,
            waypoints="roadmap",
            obstacle_detection_radius=0.3,
        )
        r = mj_saferl.run_episode(cfg)
        s = r.summary
        assert s["reached"] == 1 and s["collision_free"] and s["obstacle_violations"] == 0 and s["sim_seconds"] < 7.0
        paths[sy] = r.log["positions"][:, 0]
    n = min(len(paths[1.0]), len(paths[-1.0]))
    mirror = np.max(np.abs(paths[1.0][:n] * (1.0, -1.0) - paths[-1.0][:n]))
    assert mirror < 1e-4, mirror  # common sense: mm apart (k = 1 moves this path by 3 mm against k = 0)
