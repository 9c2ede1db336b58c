"""cbf's joint QP keeps its Clarabel solver while the sensed pairs and obstacle rows stay, and updates only the
data: the commands are those of a solver built anew each call, to the solver's tolerance (1e-7)."""

import dataclasses

import numpy as np
import pytest

pytest.importorskip("clarabel")

import mj_saferl  # noqa: E402
from mj_saferl.methods import MethodSetup, make_method  # noqa: E402
from mj_saferl.scenarios import make_episode  # noqa: E402
from mj_saferl.core.obstacles import distance  # noqa: E402


@pytest.mark.parametrize("scenario", ["blocks", "corridor"])
def test_kept_joint_solver_gives_the_commands_of_a_new_one(scenario):
    cfg = mj_saferl.resolve(scenario=scenario, robots=10, seed=100, method="cbf", vmax=1.0, control_period=0.01)
    ep = make_episode(cfg, 3)
    dt = 0.01
    setup = MethodSetup(cfg, "integrator", ep.goals, None, 1.0, 0.1, dt, 1.0, None, ep.obstacles)
    kept, fresh = make_method("cbf", setup), make_method("cbf", dataclasses.replace(setup))
    p, active = np.array(ep.starts, float), np.ones(len(ep.starts), bool)
    worst, near = 0.0, np.inf
    for k in range(600):  # 6 s of Euler steps along the kept solver's commands
        u = kept.control(k * dt, p, None, np.zeros_like(p), active)
        fresh._joint_cache = None  # a new solver for every call: the form before the cache
        u_new = fresh.control(k * dt, p, None, np.zeros_like(p), active)
        worst = max(worst, float(np.max(np.abs(u - u_new))))
        near = min(near, min(float(np.min(distance(o, p))) for o in ep.obstacles))
        p = p + dt * u
    s, s_new = kept.summary(), fresh.summary()
    assert worst <= 1e-6, worst
    assert s["joint_fallbacks"] == s_new["joint_fallbacks"] == 0
    assert s_new["joint_solver_builds"] == s_new["qp_calls"] > 100  # the reference never reuses
    assert s["joint_solver_builds"] < s["qp_calls"] / 5, s  # the kept solver is reused most calls
    assert near < kept.obstacle_range  # obstacle rows were among the data updated
