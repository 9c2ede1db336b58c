"""The fast paths compute what the straightforward versions compute."""

import numpy as np
import pytest

from mj_saferl.safety.audit import Auditor
from mj_saferl.core.potential import neighbour_pairs, potential_and_gradient
from mj_saferl.sim import ROBOT_MODELS, Sim


@pytest.mark.parametrize("kind", ["integrator", "unicycle"])
def test_state_views_match_indexing(kind):
    sim = Sim(ROBOT_MODELS[kind], 7, 0.05, 0.002)
    rng = np.random.default_rng(0)
    sim.set_pose(rng.uniform(-3, 3, (7, 2)), rng.uniform(-3, 3, 7))
    sim.apply(rng.uniform(-1, 1, (7, 2)))
    sim.step(3)
    q, v = sim.data.qpos, sim.data.qvel
    np.testing.assert_array_equal(sim.positions(), q[sim.qadr[:, :2]])
    np.testing.assert_array_equal(sim.velocities(), v[sim.dadr[:, :2]])
    p = sim.positions()
    sim.step()
    assert not np.array_equal(p, sim.positions())  # a copy, not a view that moves on
    if kind == "unicycle":
        np.testing.assert_array_equal(sim.headings(), q[sim.qadr[:, 2]])


def test_kdtree_paths_match_dense():
    rng = np.random.default_rng(2)
    p = rng.uniform(-6, 6, (300, 2))
    active = rng.random(300) > 0.1
    d_ij = neighbour_pairs(p, 1.0, active)  # KD-tree (300 > DENSE_LIMIT)
    a, b = np.triu_indices(300, 1)
    keep = active[a] & active[b] & (np.linalg.norm(p[a] - p[b], axis=1) <= 1.0)
    assert set(zip(d_ij[0], d_ij[1])) == set(zip(a[keep], b[keep]))
    V, g = potential_and_gradient(p, 1.0, 0.001, active)
    assert V.shape == (300,) and np.all(V[~active] == 0)
    # audit: KD-tree pair selection vs all pairs over a random walk with close encounters
    dense, tree = Auditor(0.1, dense_limit=10**6), Auditor(0.1, dense_limit=2)
    q = rng.uniform(-2, 2, (40, 2))
    for k in range(200):
        q1 = q + rng.normal(0, 0.03, q.shape)
        act = rng.random(40) > 0.05
        assert dense.update(k, q, q1, act) == tree.update(k, q, q1, act)
        q = q1
    assert dense.summary() == tree.summary()
