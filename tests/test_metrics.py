"""Per-episode metrics on hand-made trajectories with known answers, and on a real episode log."""

import math

import numpy as np
import pytest

from mj_saferl.experiments.metrics import (
    METRIC_COLUMNS,
    at_goal,
    control_effort,
    cost_J,
    cost_ratio,
    deadlock,
    episode_metrics,
    path_length,
    path_ratio,
    per_robot_metrics,
    time_to_goal,
    wall_per_sim_second,
)
from mj_saferl.config import Config

DT = 0.01
INTEGRATOR = Config(dynamics="integrator", robots=3, reach_tolerance=0.055)
UNICYCLE = Config(dynamics="unicycle", robots=3, goal_radius=1.0)
SUMMARY = {
    "violations": 2,
    "min_distance": 0.3,
    "min_swept_distance": 0.25,
    "robot_contacts": 1,
    "wall_seconds": 1.5,
    "sim_seconds": 3.0,
}


def make_log(t, positions, controls=None, errors=None, active=None):
    S, N = positions.shape[:2]
    return {
        "time": t,
        "positions": positions,
        "controls": np.zeros((S, N, 2), np.float32) if controls is None else np.asarray(controls, np.float32),
        "errors": np.zeros((S, N), np.float32) if errors is None else np.asarray(errors, np.float32),
        "active": np.ones((S, N), bool) if active is None else active,
    }


def along_x(t, goals, distance):
    """Robots on the x axis at the given (S, N) distances short of their goals."""
    p = np.repeat(goals[None], len(t), axis=0)
    p[..., 0] -= distance
    return p


def times(T):
    return np.arange(round(T / DT) + 1) * DT


def from_on(t, *changes):
    """Piecewise-constant signal: each (t0, value) holds from the sample at t0 on."""
    x = np.empty_like(t)
    for t0, value in changes:
        x[t > t0 - DT / 2] = value
    return x


def test_l_shaped_path_length_and_ratio():
    t = times(7.0)  # 1 m/s: 3 m along x, then 4 m along y
    p = np.stack([np.minimum(t, 3.0), np.maximum(t - 3.0, 0.0)], axis=-1)[:, None]
    goal = np.array([[3.0, 4.0]])
    log = make_log(t, p)
    assert path_length(log) == pytest.approx([7.0], abs=1e-9)
    assert path_ratio(log, goal) == pytest.approx([7.0 / 5.0], abs=1e-9)
    log["active"] = (t < 5.0 - DT / 2)[:, None]  # inactive from t = 5: only the first 5 m count
    assert path_length(log) == pytest.approx([5.0], abs=1e-9)


def test_time_to_goal_and_makespan():
    t = times(3.0)
    goals = np.array([[1.0, 0.0], [0.0, 2.0], [-1.0, -1.0]])
    dist = np.stack(
        [
            np.maximum(1.0 - t, 0.0),  # within 0.055 from t = 0.95 on
            from_on(t, (0, 0.5), (1.2, 0.0), (2.0, 0.5)),  # in at 1.2, out again at 2.0
            from_on(t, (0, 1.0), (0.3, 0.0), (0.6, 1.0), (1.0, 0.02)),
        ],  # in, out, in for good at 1.0
        axis=1,
    )
    log = make_log(t, along_x(t, goals, dist))
    ttg = time_to_goal(log, INTEGRATOR, goals)
    assert ttg[0] == pytest.approx(0.95) and np.isnan(ttg[1]) and ttg[2] == pytest.approx(1.0)
    np.testing.assert_array_equal(at_goal(log, INTEGRATOR, goals), [True, False, True])
    m = episode_metrics(log, SUMMARY, INTEGRATOR, goals)
    assert math.isnan(m["makespan"]) and not m["success"]
    assert m["fraction_at_goal"] == pytest.approx(2 / 3) and m["mean_time_to_goal"] == pytest.approx(0.975)
    reached = {k: v if k == "time" else v[:, [0, 2]] for k, v in log.items()}
    m = episode_metrics(reached, SUMMARY, INTEGRATOR, goals[[0, 2]])
    assert m["success"] and m["makespan"] == pytest.approx(1.0)
    assert not m["deadlock"]  # resting at the goals for 2 s is no deadlock


def test_constant_control_effort():
    T, u = 4.0, np.array([0.3, -0.4])  # |u|^2 = 0.25
    t = times(T)
    log = make_log(t, np.zeros((len(t), 1, 2)), controls=np.tile(u, (len(t), 1, 1)))
    assert control_effort(log) == pytest.approx([0.25 * T], rel=1e-6)
    assert cost_J(log) == pytest.approx([0.25 * T], rel=1e-6)  # z~ = 0


def test_exponential_decay_cost_matches_optimal_value():
    T, z0 = 5.0, np.array([3.0, -4.0])  # ||z0||^2 = 25
    t = times(T)
    zt = z0 * np.exp(-t)[:, None]  # z~(t) = z0 e^{-t}, u = -z~
    log = make_log(t, zt[:, None], controls=-zt[:, None], errors=np.linalg.norm(zt, axis=1)[:, None])
    J = 25.0 * (1.0 - np.exp(-2 * T))
    # the documented rules in closed form: left sum for ||u||^2, trapezoid for ||z~||^2 (geometric series)
    q = np.exp(-2 * DT)
    left = 25.0 * DT * (1 - np.exp(-2 * T)) / (1 - q)
    assert control_effort(log) == pytest.approx([left], rel=1e-6)
    assert cost_J(log) == pytest.approx([left * (1 + (1 + q) / 2)], rel=1e-6)
    # and the documented tolerance against the exact integral: lam dt with lam = 1/s
    assert cost_J(log) == pytest.approx([J], rel=DT)
    assert cost_ratio(log, INTEGRATOR) == pytest.approx([1.0], rel=DT)
    assert np.isnan(cost_ratio(log, UNICYCLE)).all()


def stall_log(stall_speed, stall=(1.0, 4.0), T=6.0):
    """Robots 0, 1 head for far goals at 1 m/s, slowed to stall_speed over the stall interval; robot 2
    sits at its goal."""
    t = times(T)
    goals = np.array([[20.0, 0.0], [-20.0, 5.0], [3.0, 3.0]])
    slow = (t > stall[0] - DT / 2) & (t < stall[1] - DT / 2)
    travelled = np.concatenate([[0.0], np.cumsum(np.where(slow, stall_speed, 1.0)[:-1] * DT)])
    dist = np.stack([20.0 - travelled, 20.0 - travelled, np.zeros_like(t)], axis=1)
    return make_log(t, along_x(t, goals, dist)), goals


def test_deadlock_on_stall_only():
    log, goals = stall_log(0.0, stall=(1.0, 7.0), T=9.0)  # a 6 s stall, window 5 s
    stalled, when = deadlock(log, INTEGRATOR, goals)
    # the first window short of 5 s * 0.01 m/s net progress per pending robot starts 0.05 s before the stall
    assert stalled and 0.95 < when <= 1.0
    m = episode_metrics(log, SUMMARY, INTEGRATOR, goals)
    assert m["deadlock"] and m["deadlock_time"] == when
    stalled, when = deadlock(log, INTEGRATOR, goals, window=6.5)  # the stall lasts 6 s
    assert not stalled and math.isnan(when)
    for slow_log, slow_goals in (
        stall_log(0.02, stall=(1.0, 7.0), T=9.0),  # slow but moving: 2 cm/s
        stall_log(0.0, stall=(1.0, 4.5), T=9.0),
    ):  # 3.5 s < 5 s
        assert not deadlock(slow_log, INTEGRATOR, slow_goals)[0]
    log, goals = stall_log(0.0, stall=(1.0, 7.0), T=9.0)
    log["positions"][:, 1, 0] = goals[1, 0] - 20.0 + log["time"]  # robot 1 keeps moving at 1 m/s
    assert not deadlock(log, INTEGRATOR, goals)[0]


def circling_log(inward, T=30.0, speed=1.0, radius=2.0):
    """Two robots circling their own goals (+-3, 0) at ``speed`` m/s on circles of ``radius`` m that
    shrink at ``inward`` m/s: a livelock for small ``inward``, a spiral that gets there for larger."""
    t = times(T)
    goals = np.array([[3.0, 0.0], [-3.0, 0.0]])
    rho = np.maximum(radius - inward * t, 0.0)
    phase = speed / radius * t
    ring = np.stack([np.cos(phase), np.sin(phase)], axis=-1)
    p = goals[None] + rho[:, None, None] * np.stack([ring, -ring], axis=1)
    return make_log(t, p), goals


def test_deadlock_catches_livelock_and_spares_slow_progress():
    for inward in (0.0, 0.001):  # 1 m/s for 20 s with 0 or 2 cm of progress (the livelock)
        log, goals = circling_log(inward)
        assert np.all(path_length(log) > 29.0)  # they are moving
        stalled, when = deadlock(log, INTEGRATOR, goals)
        assert stalled and when == 0.0
    log, goals = circling_log(0.05, T=38.0)  # the same circling at 1 m/s, but 5 cm/s closer each second
    assert not deadlock(log, INTEGRATOR, goals)[0]
    # a slow exponential approach near the goal: 0.1/s from 0.2 m, in the 0.055 m tolerance after 12.9 s;
    # it moves 2 cm/s at first and 0.6 cm/s at the end, under any absolute speed bar, yet it is progress
    t = times(20.0)
    goals = np.array([[1.0, 0.0], [0.0, 2.0], [-1.0, -1.0]])
    dist = np.stack([0.2 * np.exp(-0.1 * t)] * 3, axis=1)
    log = make_log(t, along_x(t, goals, dist))
    assert at_goal(log, INTEGRATOR, goals).all()
    assert not deadlock(log, INTEGRATOR, goals)[0]
    assert deadlock(log, INTEGRATOR, goals, fraction=0.5)[0]  # asking for half of what is left per window
    with pytest.raises(ValueError, match="fraction"):
        deadlock(log, INTEGRATOR, goals, fraction=0.0)


def test_unicycle_arrival_by_active():
    t = times(9.0)
    goals = np.array([[10.0, 0.0], [10.0, 0.0], [10.0, 0.0]])
    dist = np.stack(
        [
            5.0 - t,  # deactivated at t = 2 (3 m out), keeps sliding
            np.maximum(5.0 - 1.1 * t, 0.5),  # within 1 m from t = 3.64 on, stays active
            np.full_like(t, 3.0),
        ],
        axis=1,
    )  # never arrives, stands still
    active = np.ones((len(t), 3), bool)
    active[t > 2.0 - DT / 2, 0] = False
    log = make_log(t, along_x(t, goals, dist), active=active)
    log["headings"] = np.zeros((len(t), 3))
    ttg = time_to_goal(log, UNICYCLE, goals)
    assert ttg[:2] == pytest.approx([2.0, 3.64]) and np.isnan(ttg[2])
    assert path_length(log)[0] == pytest.approx(2.0)
    m = episode_metrics(log, SUMMARY, UNICYCLE, goals)
    assert not m["success"] and m["fraction_at_goal"] == pytest.approx(2 / 3)
    assert math.isnan(m["cost_ratio"]) and math.isnan(m["makespan"])
    assert m["deadlock"] and m["deadlock_time"] == pytest.approx(3.64)  # robot 2 alone left pending


def test_summary_columns_and_wall_time():
    log, goals = stall_log(1.0)
    m = episode_metrics(log, SUMMARY, INTEGRATOR, goals)
    assert (m["violations"], m["min_distance"], m["min_swept_distance"], m["robot_contacts"]) == (2, 0.3, 0.25, 1)
    assert wall_per_sim_second(SUMMARY) == m["wall_per_sim_second"] == 0.5


@pytest.mark.parametrize(
    "key, value, match",
    [
        ("controls", np.zeros((5, 3, 2)), r"log\['controls'\]: got shape \(5, 3, 2\), expected"),
        ("errors", np.zeros((601, 2)), r"log\['errors'\]: got shape \(601, 2\), expected \(S, N\) = \(601, 3\)"),
        ("positions", np.zeros((601, 3)), r"log\['positions'\]: got shape \(601, 3\)"),
        ("time", np.zeros(601), r"log\['time'\]: .*expected strictly increasing"),
    ],
)
def test_bad_log_names_the_argument(key, value, match):
    log, goals = stall_log(0.0)
    log[key] = value
    with pytest.raises(ValueError, match=match):
        episode_metrics(log, SUMMARY, INTEGRATOR, goals)


def test_bad_goals_summary_config():
    log, goals = stall_log(0.0)
    with pytest.raises(ValueError, match=r"goals: got shape \(2, 2\), expected \(N, 2\) = \(3, 2\)"):
        per_robot_metrics(log, INTEGRATOR, goals[:2])
    with pytest.raises(ValueError, match="summary: missing key 'robot_contacts'"):
        episode_metrics(log, {k: v for k, v in SUMMARY.items() if k != "robot_contacts"}, INTEGRATOR, goals)
    with pytest.raises(ValueError, match="config.dynamics: got 'boat'"):
        at_goal(log, Config(dynamics="boat"), goals)
    with pytest.raises(ValueError, match="log: missing keys \\['active'\\]"):
        path_length({k: v for k, v in log.items() if k != "active"})


def test_real_episode():
    from mj_saferl import resolve
    from mj_saferl import run_episode
    from mj_saferl.scenarios import goal_positions

    res = run_episode(resolve(dynamics="integrator", robots=3, duration=5.0, seed=0))
    goals = goal_positions(res.config)
    m = episode_metrics(res.log, res.summary, res.config, goals)
    assert list(m) == list(METRIC_COLUMNS)
    assert all(type(m[k]) is tp for k, tp in METRIC_COLUMNS.items())
    r = per_robot_metrics(res.log, res.config, goals)
    assert all(v.shape == (3,) for v in r.values())
    assert m["fraction_at_goal"] == res.summary["reached"] / 3 and m["success"] == res.summary["all_reached"]
    p = res.log["positions"]
    start, end = np.linalg.norm(p[0] - goals, axis=1), np.linalg.norm(p[-1] - goals, axis=1)
    assert np.all(r["path_length"] >= np.linalg.norm(p[-1] - p[0], axis=1) - 1e-9)
    assert np.all(r["path_ratio"] >= 1 - end / start - 1e-9)  # >= 1 for a robot that reached its goal
    assert np.all(r["cost_J"] > r["control_effort"]) and np.all(r["control_effort"] > 0)
    assert m["path_length"] == pytest.approx(r["path_length"].mean())
    assert m["wall_per_sim_second"] > 0
