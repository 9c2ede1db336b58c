"""The waypoint roadmap (core/roadmap.py): its paths avoid every obstacle by the clearance and reach the goal."""

import numpy as np
import pytest

from mj_saferl.config import ConfigError, resolve
from mj_saferl.core import obstacles as ob
from mj_saferl.core.roadmap import ROBOT_FACTOR, Roadmap
from mj_saferl.scenarios import make_episode, obstacle_safety_distance


def _closest(obstacles, safe, path):
    """min over the path's segments and the obstacles of (swept surface distance - r_o)."""
    P = ob.pack(tuple(obstacles), 0.0, 1.0)
    return min(
        ob.swept_distance(P.kind[k], P.geo[k], *path[a], *path[a + 1]) - safe[k]
        for k in range(len(P.kind))
        for a in range(len(path) - 1)
    )


@pytest.mark.parametrize(
    "scenario,robots", [("doorway", 10), ("warehouse", 10), ("blocks", 10), ("corridor", 10), ("warehouse", 50)]
)
def test_every_robot_has_a_path_to_its_goal_clear_of_every_obstacle(scenario, robots):
    cfg = resolve(scenario=scenario, robots=robots, seed=3)
    ep = make_episode(cfg, 3)
    safe = ob.pack(ep.obstacles, obstacle_safety_distance(cfg), 1.0).safe
    rm = Roadmap(ep.obstacles, safe, ep.goals, 0.1)
    assert rm.summary()["nodes"] > 0
    for i in range(robots):
        path = rm.path(ep.starts[i], i)
        np.testing.assert_allclose(path[-1], ep.goals[i])
        # every segment keeps the robot's clearance (ROBOT_FACTOR x 0.1 beyond r_o, less the band's slack)
        assert _closest(ep.obstacles, safe, path) > ROBOT_FACTOR * 0.1 - 0.02 - 1e-9


def test_the_waypoint_goes_around_a_wall_and_is_the_goal_once_in_sight():
    wall = (ob.Obstacle("segment", a=(0.0, -2.0), b=(0.0, 2.0)),)
    goals = np.array([[2.0, 0.0], [-1.0, 3.0]])
    rm = Roadmap(wall, np.array([0.1]), goals, 0.1)
    out = goals.copy()
    rm.waypoints(np.array([[-2.0, 0.0], [-1.0, 2.5]]), np.ones(2, bool), out)
    # robot 0: straight at the wall -> a corner of the wall's grown rectangle (|y| = 2 + 0.01 + 0.25)
    assert abs(out[0, 0]) == pytest.approx(0.01 + 0.25) and abs(out[0, 1]) == pytest.approx(2.26)
    np.testing.assert_allclose(out[1], goals[1])  # robot 1 sees its goal
    # the path is the shorter way round and is as long as the straight segments through the corner
    path = rm.path(np.array([-2.0, 0.3]), 0)
    assert path[1][1] > 0 and len(path) == 4
    length = np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1))
    assert length < 2 * np.hypot(2.0, 2.26) + 0.6


def test_an_inactive_robot_keeps_its_row_a_robot_in_the_band_gets_a_corner_and_a_shut_in_one_its_waypoint():
    box = (ob.Obstacle("box", centre=(0.0, 0.0), half_sizes=(1.0, 1.0)),)
    rm = Roadmap(box, np.array([0.1]), np.array([[3.0, 0.0], [-3.0, 0.0]]), 0.1)
    out = np.array([[9.0, 9.0], [7.0, 7.0]])
    rm.waypoints(np.array([[-3.0, 0.0], [1.05, 0.0]]), np.array([False, True]), out)
    np.testing.assert_allclose(out[0], [9.0, 9.0])
    # robot 1 stands 0.05 m from the box's face (inside r_o + clearance): it still sees the corners of its side
    np.testing.assert_allclose(np.abs(out[1]), [1.25, 1.25])
    assert out[1, 0] > 0
    # a robot shut inside four walls, its goal outside: no node inside leads there; it keeps its waypoint
    walls = ob.arena_walls(1.0, 1.0)
    rm = Roadmap(walls, np.full(4, 0.1), np.array([[3.0, 0.0]]), 0.1)
    out = np.array([[5.0, 5.0]])
    rm.waypoints(np.array([[0.0, 0.0]]), np.ones(1, bool), out)
    np.testing.assert_allclose(out[0], [5.0, 5.0])
    with pytest.raises(ValueError, match="sees no waypoint"):
        rm.path(np.array([0.0, 0.0]), 0)


def test_bad_waypoint_settings_are_refused_in_one_line():
    with pytest.raises(ConfigError, match="waypoints: got 'maybe'"):
        resolve(waypoints="maybe")
    with pytest.raises(ConfigError, match="waypoint_clearance: got -0.1"):
        resolve(waypoint_clearance=-0.1)


WALL = [{"kind": "segment", "a": [0.0, -1.5], "b": [0.0, 1.5]}]


@pytest.mark.parametrize("method", ["critic+guard", "orca", "cbf"])
def test_a_robot_whose_goal_is_behind_a_wall_goes_round_it_with_the_roadmap(method):
    import mj_saferl

    base = dict(
        robots=1,
        starts=[[-2, 0.1]],
        goals=[[2, 0.1]],
        obstacles=WALL,
        duration=20,
        method=method,
        vmax=1.0,
        control_period=0.01,
        end_when_reached=True,
        obstacle_detection_radius=0.3,
    )
    stuck = mj_saferl.run_episode(mj_saferl.resolve(**base)).summary
    assert stuck["reached"] == 0 and stuck["final_max_goal_distance"] > 2.0  # the local minimum in front
    s = mj_saferl.run_episode(mj_saferl.resolve(**base, waypoints="roadmap")).summary
    assert s["reached"] == 1 and s["sim_seconds"] < 15
    assert s["obstacle_violations"] == 0 and s["obstacle_contacts"] == 0 and s["min_obstacle_swept_distance"] > 0.1
    assert s["waypoints"]["nodes"] == 4


def test_the_obstacle_term_of_10_reaches_R_o_only():
    # a robot passing 0.5 m from a wall: with R_o = 0.3 the wall's term is 0 all along (the same run as with no
    # wall, to the last bit); with R_o = R = 1 it pushes the robot off its line
    import mj_saferl

    base = dict(robots=1, starts=[[-2, 0.5]], goals=[[2, 0.5]], duration=4, method="potential-optimal")
    wall = [{"kind": "segment", "a": [-3.0, 0.0], "b": [3.0, 0.0]}]
    free = mj_saferl.run_episode(mj_saferl.resolve(**base)).log["positions"]
    near = mj_saferl.run_episode(mj_saferl.resolve(**base, obstacles=wall, obstacle_detection_radius=0.3))
    far = mj_saferl.run_episode(mj_saferl.resolve(**base, obstacles=wall)).log["positions"]
    np.testing.assert_array_equal(near.log["positions"], free)
    assert near.summary["min_obstacle_distance"] < 0.51
    assert np.max(far[:, 0, 1]) > 0.55


def test_bad_obstacle_detection_radius_is_refused_in_one_line():
    with pytest.raises(
        ConfigError,
        match=r"obstacle_detection_radius: got 0.05, expected obstacle_safety_distance "
        r"r_o = 0.1 < R_o <= detection_radius R = 1",
    ):
        resolve(obstacle_detection_radius=0.05)
    with pytest.raises(
        ConfigError,
        match=r"obstacles\[0\].safety_distance: got 0.4, expected < the obstacle detection "
        r"radius R_o = 0.3",
    ):
        resolve(
            obstacle_detection_radius=0.3,
            robots=2,
            starts=[[-3, 0], [3, 3]],
            goals=[[5, 0], [-5, 0]],
            obstacles=[{"kind": "disc", "centre": [0, 2], "radius": 0.2, "safety_distance": 0.4}],
        )


def test_the_nodes_sit_outside_the_critics_obstacle_band_where_there_is_room():
    from mj_saferl.experiments.episode import episode_roadmap, obstacle_pack

    cfg = resolve(scenario="doorway", robots=10, seed=1, obstacle_detection_radius=0.3, waypoints="roadmap")
    ep = make_episode(cfg, 3)
    rm = episode_roadmap(cfg, ep, obstacle_pack(cfg, ep.obstacles), None)
    assert rm.summary()["node_distance"] == 0.3 and rm.connects(ep.starts).all()
    d = np.array([min(ob.distance(o, n[None])[0] for o in ep.obstacles) for n in rm.nodes])
    assert len(d) == 8 and np.all(d > 0.3 - 1e-9)  # every corner of the two walls, 0.3 m beyond their surface
    # R_o = R = 1 m: nodes 1 m out where free, else 0.25 m out; every path still keeps 0.05 m beyond r_o
    cfg = resolve(scenario="doorway", robots=10, seed=1, waypoints="roadmap")
    rm = episode_roadmap(cfg, ep, obstacle_pack(cfg, ep.obstacles), None)
    assert rm.connects(ep.starts).all()
    for i in range(cfg.robots):
        assert _closest(ep.obstacles, np.full(2, 0.1), rm.path(ep.starts[i], i)) > ROBOT_FACTOR * 0.1 - 1e-9


def test_an_env_refuses_waypoints_in_one_line():
    from mj_saferl import envs

    with pytest.raises(ConfigError, match="waypoints: got 'roadmap', expected 'none' in an env"):
        envs.parallel_env(scenario="doorway", waypoints="roadmap", vmax=1.0)


def test_robots_going_opposite_ways_round_a_box_take_opposite_sides_keep_right():
    # a square between two robots swapping ends along its axis: both ways round are equally long; with the
    # passing side each takes the one on its right (robot 0 heading +x: y < 0; robot 1 heading -x: y > 0)
    box = (ob.Obstacle("box", centre=(0.0, 0.0), half_sizes=(1.0, 1.0)),)
    starts, goals = np.array([[-3.0, 0.0], [3.0, 0.0]]), np.array([[3.0, 0.0], [-3.0, 0.0]])
    rm = Roadmap(box, np.array([0.1]), goals, 0.1)
    for i, side in ((0, -1.0), (1, 1.0)):
        path = rm.path(starts[i], i)
        assert np.all(path[1:-1, 1] * side > 1.0)  # every node of it on the robot's right of the axis
    # a start 0.15 m left of the axis (the left way shorter by ~0.15 m): still the right way
    path = rm.path(np.array([-3.0, 0.15]), 0)
    assert np.all(path[1:-1, 1] < -1.0)
    # without the area term the costs are the path lengths: the two ways round tie (robot 0's cost-to-go from the
    # corners before the box, above and below its axis); with it, above costs more than the length, below less
    flat = Roadmap(box, np.array([0.1]), goals, 0.1, keep_right=0.0)
    up = int(np.argmin(np.linalg.norm(rm.nodes - (-1.25, 1.25), axis=1)))
    down = int(np.argmin(np.linalg.norm(rm.nodes - (-1.25, -1.25), axis=1)))
    assert flat.D[0, up] == pytest.approx(flat.D[0, down]) == pytest.approx(2.5 + np.hypot(1.75, 1.25))
    assert rm.D[0, up] > flat.D[0, up] + 0.02 and rm.D[0, down] < flat.D[0, down] - 0.02
    with pytest.raises(ValueError, match="keep_right: got -1"):
        Roadmap(box, np.array([0.1]), goals, 0.1, keep_right=-1.0)


def test_the_passing_side_is_critic_sat_s_and_the_baselines_keep_the_shortest_path():
    import mj_saferl
    from mj_saferl.config import ConfigError
    from mj_saferl.core.roadmap import KEEP_RIGHT

    for dyn in ("integrator", "unicycle"):
        assert mj_saferl.resolve(method="critic-sat", dynamics=dyn).waypoint_passing_side == KEEP_RIGHT
        for m in ("orca", "cbf", "critic+guard"):  # with the passing side ORCA lost 10 / 28 unicycle episodes
            assert mj_saferl.resolve(method=m, dynamics=dyn).waypoint_passing_side == 0.0
    assert mj_saferl.resolve(method="orca", waypoint_passing_side=0.05).waypoint_passing_side == 0.05
    with pytest.raises(ConfigError, match=r"waypoint_passing_side: got -1.0, expected a finite number >= 0"):
        mj_saferl.resolve(waypoint_passing_side=-1)
