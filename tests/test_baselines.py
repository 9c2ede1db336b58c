"""Baselines ORCA (RVO2) and CBF (Clarabel): control() on a tiny Euler loop, the CBF's constraints, the
si -> unicycle map, and full MuJoCo episodes through Config(method=...)."""

import dataclasses
import json
from types import SimpleNamespace

import numpy as np
import pytest

pytest.importorskip("pyrvo")
pytest.importorskip("clarabel")

from mj_saferl.safety.audit import swept_min_distance
from mj_saferl.methods.baselines import CbfMethod, OrcaMethod, goal_velocity, si_to_unicycle
from mj_saferl.methods import MethodSetup, make_method
from mj_saferl.methods.cbf import CbfOptions

R, r, DT, VMAX = 1.0, 0.1, 0.002, 1.0


def make_setup(goals, dynamics="integrator", turn_rate_max=None, **cfg):
    config = SimpleNamespace(**{"vmax": VMAX, "turn_rate_max": turn_rate_max, **cfg})  # options: the defaults
    return MethodSetup(config, dynamics, np.asarray(goals, float), None, R, r, DT, VMAX, turn_rate_max)


def euler_run(method, p, goals, T=30.0, headings=None, tol=0.05):
    """Integrate u exactly as commanded (integrator: p' = u; unicycle: p' = v h(th), th' = w).
    Returns (time to reach all goals within tol or None, smallest centre distance incl. between samples)."""
    p = np.array(p, float)
    th = None if headings is None else np.array(headings, float)
    v = np.zeros_like(p)
    dmin = np.inf
    for k in range(int(T / DT)):
        u = method.control(k * DT, p, th, v, np.ones(len(p), bool))
        if th is None:
            v = u
        else:
            v = u[:, :1] * np.column_stack([np.cos(th), np.sin(th)])
            th = th + DT * u[:, 1]
        p_new = p + DT * v
        dmin = min(dmin, float(swept_min_distance(p[0], p_new[0], p[1], p_new[1])))
        p = p_new
        if np.all(np.linalg.norm(p - goals, axis=1) <= tol):
            return k * DT, dmin
    return None, dmin


@pytest.mark.parametrize("cls", [OrcaMethod, CbfMethod])
def test_head_on_integrators_pass_and_reach(cls):
    starts = np.array([[-2.0, 0.0], [2.0, 0.02]])
    goals = np.array([[2.0, 0.0], [-2.0, 0.02]])
    t, dmin = euler_run(cls(make_setup(goals)), starts, goals)
    assert t is not None and t <= 30.0
    assert dmin > r


@pytest.mark.parametrize("cls", [OrcaMethod, CbfMethod])
def test_head_on_unicycles_pass(cls):
    # unicycles driving the look-ahead point; they reach the goal region (the episode's radius is 1 m)
    starts = np.array([[-2.0, 0.0], [2.0, 0.02]])
    goals = np.array([[2.0, 0.0], [-2.0, 0.02]])
    m = cls(make_setup(goals, "unicycle", turn_rate_max=4.0))
    t, dmin = euler_run(m, starts, goals, T=20.0, headings=[0.3, np.pi - 0.3], tol=0.2)
    assert t is not None and dmin > r


@pytest.mark.parametrize("joint", [True, False])
def test_cbf_output_satisfies_its_constraints(rng, joint):
    for trial in range(20):
        n = 12
        p = rng.uniform(-1.2, 1.2, (n, 2))
        keep = [0]  # pairs start outside D_s (then the QP is feasible)
        for i in range(1, n):
            if np.min(np.linalg.norm(p[keep] - p[i], axis=1)) > 0.13:
                keep.append(i)
        p = p[keep]
        goals = rng.uniform(-3, 3, (len(p), 2))
        m = _cbf(goals, joint=joint)
        u = m.control(0.0, p, None, np.zeros_like(p), np.ones(len(p), bool))
        assert np.all(np.linalg.norm(u, axis=1) <= VMAX * (1 + 1e-6))
        nominal = goal_velocity(p, goals, 1.0, VMAX)
        for i in range(len(p)):
            d = p[i] - p
            dist2 = np.einsum("ij,ij->i", d, d)
            nb = (dist2 <= R**2) & (np.arange(len(p)) != i)
            if joint:  # the pair rows on u_i - u_j, whole: -2 d^T (u_i - u_j) <= gamma h
                lhs, rhs = -2 * np.einsum("ij,ij->i", d[nb], u[i] - u[nb]), m.gamma * (dist2[nb] - m.Ds**2)
            else:  # the split: robot i takes half of each row on its own velocity
                lhs, rhs = -2 * d[nb] @ u[i], 0.5 * m.gamma * (dist2[nb] - m.Ds**2)
            assert np.all(lhs <= rhs + 1e-6), (trial, i, lhs - rhs)
            if not nb.any():
                np.testing.assert_allclose(u[i], nominal[i])  # no neighbour: the nominal is optimal
        assert m.summary()["infeasible_stops"] == 0 and m.summary()["joint_fallbacks"] == 0


def _cbf(goals, **options):
    return CbfMethod(dataclasses.replace(make_setup(goals), options=CbfOptions(**options)))


def test_cbf_ignores_inactive_and_stops_when_infeasible():
    goals = np.array([[5.0, 0.0], [5.0, 1.0], [-5.0, 0.0], [0.0, 0.5]])
    p = np.array([[0.0, 0.0], [0.11, 0.0], [-0.11, 0.0], [0.0, 0.3]])  # 0 squeezed inside D_s by 1 and 2
    active = np.array([True, True, True, False])
    m = _cbf(goals, joint=False)  # the split: robot 0's own half-rows point both ways
    u = m.control(0.0, p, None, np.zeros_like(p), active)
    np.testing.assert_array_equal(u[0], 0.0)  # must go both ways: stopped
    assert m.summary()["infeasible_stops"] == 1 and m.summary()["infeasible_calls"] == 1
    assert u[1, 0] > 0 and u[2, 0] < 0  # the others are pushed out
    # the inactive robot 3 (0.3 m away) is not a neighbour: same result without it
    u3 = _cbf(goals[:3], joint=False).control(0.0, p[:3], None, np.zeros((3, 2)), active[:3])
    np.testing.assert_allclose(u[:3], u3)
    # the joint QP (default) solves the same squeeze: 1 and 2 move out fast enough for both of 0's rows
    m = _cbf(goals)
    u = m.control(0.0, p, None, np.zeros_like(p), active)
    d, h = p[0] - p[1:3], 0.11**2 - m.Ds**2
    assert np.all(-2 * np.einsum("ij,ij->i", d, u[0] - u[1:3]) <= m.gamma * h + 1e-6)
    assert m.summary()["joint_fallbacks"] == 0 and m.summary()["infeasible_stops"] == 0
    assert u[1, 0] > 0 and u[2, 0] < 0
    np.testing.assert_allclose(u[:3], _cbf(goals[:3]).control(0.0, p[:3], None, np.zeros((3, 2)), active[:3]))


def test_joint_cbf_falls_back_to_the_split_when_infeasible():
    # 2 cm apart: separating needs 2 * 0.02 * |u_0 - u_1| >= gamma (D_s^2 - 0.02^2), more than 2 vmax
    m = _cbf(np.array([[-5.0, 0.0], [5.0, 0.0]]))
    u = m.control(0.0, np.array([[0.0, 0.0], [0.02, 0.0]]), None, np.zeros((2, 2)), np.ones(2, bool))
    np.testing.assert_array_equal(u, 0.0)  # the split is infeasible for both: both stopped
    s = m.summary()
    assert s["joint_fallbacks"] == 1 and s["infeasible_calls"] == 1 and s["infeasible_stops"] == 2


def test_orca_inactive_robots_are_parked():
    goals = np.array([[2.0, 0.0], [-2.0, 0.0]])
    p = np.array([[-0.2, 0.0], [0.0, 0.0]])  # robot 1 sits in robot 0's way but has left the scene
    m = OrcaMethod(make_setup(goals))
    u = m.control(0.0, p, None, np.zeros_like(p), np.array([True, False]))
    np.testing.assert_allclose(u[0], [VMAX, 0.0], atol=1e-5)
    np.testing.assert_array_equal(u[1], 0.0)


def test_si_to_unicycle_moves_the_projected_point(rng):
    n, l, eps = 50, 0.05, 1e-8
    th = rng.uniform(-np.pi, np.pi, n)
    dp = rng.uniform(-1, 1, (n, 2))
    u = si_to_unicycle(dp, th, l, vmax=10.0, turn_rate_max=None)
    heading = lambda a: np.column_stack([np.cos(a), np.sin(a)])
    p = rng.uniform(-1, 1, (n, 2))
    # one exact unicycle step of length eps (arc), to first order in eps
    th1 = th + eps * u[:, 1]
    p1 = p + eps * u[:, :1] * heading(th + 0.5 * eps * u[:, 1])
    moved = ((p1 + l * heading(th1)) - (p + l * heading(th))) / eps
    np.testing.assert_allclose(moved, dp, atol=1e-6)
    # limits: the whole row is scaled, so the projected point keeps its direction
    lim = si_to_unicycle(dp, th, l, vmax=0.5, turn_rate_max=4.0)
    assert np.all(np.abs(lim[:, 0]) <= 0.5 + 1e-12) and np.all(np.abs(lim[:, 1]) <= 4.0 + 1e-12)
    ratio = lim / u
    np.testing.assert_allclose(ratio[:, 0], ratio[:, 1])
    assert np.all((ratio > 0) & (ratio <= 1 + 1e-12))


def test_registry_builds_both():
    goals = np.zeros((3, 2))
    assert isinstance(make_method("orca", make_setup(goals)), OrcaMethod)
    assert isinstance(make_method("cbf", make_setup(goals, "unicycle", 4.0)), CbfMethod)


def test_goal_velocity_saturates_and_stops():
    p = np.array([[0.0, 0.0], [3.0, 4.0]])
    u = goal_velocity(p, np.array([[0.01, 0.0], [0.0, 0.0]]), 20.0, 1.0)
    np.testing.assert_allclose(u, [[0.2, 0.0], [-0.6, -0.8]])
    np.testing.assert_array_equal(goal_velocity(p, p, 20.0, 1.0), 0.0)


# ---- full MuJoCo episodes ---------------------------------------------------------------------------


@pytest.mark.parametrize("method", ["orca", "cbf"])
@pytest.mark.parametrize("dynamics", ["integrator", "unicycle"])
def test_episode_head_on(method, dynamics):
    from mj_saferl import resolve
    from mj_saferl import run_episode

    extra = {"turn_rate_max": 4.0} if dynamics == "unicycle" else {}
    res = run_episode(
        resolve(dynamics=dynamics, robots=2, scenario="head-on", method=method, vmax=1.0, duration=20, seed=0, **extra)
    )
    s = res.summary
    assert s["collision_free"], s
    assert s["all_reached"], s
    json.dumps(s["method_info"])  # written to summary.json


@pytest.mark.parametrize("method", ["orca", "cbf"])
def test_episode_antipodal_10(method):
    from mj_saferl import resolve
    from mj_saferl import run_episode

    res = run_episode(
        resolve(dynamics="integrator", robots=10, scenario="antipodal", method=method, vmax=1.0, duration=20, seed=0)
    )
    assert res.summary["collision_free"], res.summary
