"""Algorithm 1: decentralisation and the update/control order."""

import numpy as np
import pytest

from mj_saferl.core.controller import SafeCriticController
from mj_saferl.core.critic import CriticParams
from mj_saferl.core.dynamics import INTEGRATOR, UNICYCLE


def _ctrl(dyn, goals, rng):
    eta = {2: 3, 4: 10}[dyn.n]
    return SafeCriticController(
        dyn, goals, rng.normal(0, 0.1, size=(len(goals), eta)), R=1.0, r=0.1, params=CriticParams(alpha=1.0, F=0.1)
    )


def _state(dyn, p, th):
    return dyn.state(p, th if dyn.n == 4 else None)


@pytest.mark.parametrize("dyn", [INTEGRATOR, UNICYCLE])
def test_robot_outside_R_does_not_change_control(dyn, rng):
    goals = np.array([[5.0, 0.0], [0.0, 5.0], [-5.0, 0.0], [0.0, -5.0]])
    p = np.array([[0.0, 0.0], [0.6, 0.2], [0.0, 3.0], [-0.3, -0.7]])
    th = rng.uniform(-np.pi, np.pi, 4)
    active = np.ones(4, dtype=bool)
    c1, c2 = _ctrl(dyn, goals, np.random.default_rng(0)), _ctrl(dyn, goals, np.random.default_rng(0))
    u1 = c1.step(_state(dyn, p, th), active, 0.01)
    q = p.copy()
    q[2] = [2.5, -1.5]  # robot 2 moves, staying > R from robot 0 (was 3.0 away, now 2.9)
    u2 = c2.step(_state(dyn, q, th), active, 0.01)
    np.testing.assert_array_equal(u1[0], u2[0])
    np.testing.assert_array_equal(c1.W[0], c2.W[0])
    # ... while moving a robot into R does change it
    c3 = _ctrl(dyn, goals, np.random.default_rng(0))
    q[2] = [0.0, 0.7]
    u3 = c3.step(_state(dyn, q, th), active, 0.01)
    assert not np.allclose(u1[0], u3[0])


def test_inactive_robots_are_not_sensed_and_not_driven(rng):
    goals = np.array([[5.0, 0.0], [-5.0, 0.0]])
    p = np.array([[0.0, 0.0], [0.3, 0.0]])
    c = _ctrl(INTEGRATOR, goals, rng)
    W1 = c.W[1].copy()
    u = c.step(p, np.array([True, False]), 0.01)
    assert np.all(u[1] == 0) and np.all(c.W[1] == W1)
    # robot 0 feels no repulsion from the inactive robot 0.3 m away: its control is the critic's alone
    assert np.all(c.last_potential == 0)


def test_repulsion_pushes_apart():
    goals = np.array([[0.0, 0.0], [0.5, 0.0]])  # goals are where they stand: only repulsion acts
    c = SafeCriticController(INTEGRATOR, goals, np.zeros((2, 3)), 1.0, 0.1, CriticParams(stabiliser=False))
    u = c.step(goals.copy(), np.ones(2, dtype=bool), 0.01)
    assert u[0, 0] < 0 < u[1, 0]
    assert u[0, 1] == pytest.approx(0.0) and u[1, 1] == pytest.approx(0.0)


def test_bad_weight_shape():
    with pytest.raises(ValueError, match=r"W0: got shape \(2, 2\), expected \(2, 3\)"):
        SafeCriticController(INTEGRATOR, np.zeros((2, 2)), np.zeros((2, 2)), 1.0, 0.1, CriticParams())
