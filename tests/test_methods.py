"""The method registry and the kernel-run methods: critic+guard, potential-optimal, end_when_reached."""

import numpy as np
import pytest

import mj_saferl
from mj_saferl.config import NO_LIMIT, ConfigError


def test_critic_guard_implies_the_guard_and_needs_vmax():
    assert mj_saferl.resolve(method="critic+guard", vmax=1.0).guard is True
    assert mj_saferl.resolve(method="critic", vmax=1.0).guard is False
    with pytest.raises(ConfigError, match=r"vmax: got None with method 'critic\+guard'"):
        mj_saferl.resolve(method="critic+guard", vmax=NO_LIMIT)  # (the robot types' default is a limit)
    with pytest.raises(ConfigError, match=r"method: got 'orka' \(did you mean 'orca'\?\)"):
        mj_saferl.resolve(method="orka")


def test_potential_optimal_is_the_unlearned_optimum():
    # one robot, nobody within R, no speed limit: (21) with W* (V* = ||z~||^2) is u* = -z~, and the weights never move
    cfg = mj_saferl.resolve(
        method="potential-optimal", robots=1, starts=[[1.0, -2.0]], goals=[[0.0, 0.0]], duration=0.1, vmax=NO_LIMIT
    )
    res = mj_saferl.run_episode(cfg)
    np.testing.assert_allclose(res.log["controls"][0, 0], [-1.0, 2.0], rtol=1e-6)
    assert np.all(res.log["weights"] == np.array([1.0, 0.0, 1.0], np.float32))
    learned = mj_saferl.run_episode(mj_saferl.resolve(**{**cfg.__dict__, "method": "critic", "vmax": NO_LIMIT}))
    assert not np.all(learned.log["weights"][-1] == learned.log["weights"][0])  # the critic learns


def test_end_when_reached_stops_the_integrator_episode_early():
    full = mj_saferl.run_episode(mj_saferl.resolve(robots=4, duration=30.0)).summary
    short = mj_saferl.run_episode(mj_saferl.resolve(robots=4, duration=30.0, end_when_reached=True)).summary
    assert full["sim_seconds"] == pytest.approx(30.0) and full["all_reached"]
    assert short["all_reached"] and short["sim_seconds"] < 20.0
