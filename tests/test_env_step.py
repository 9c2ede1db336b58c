"""The env step's shortcuts give what the long way gives: kernel.run_kept with its scratch kept across the calls of
an episode (external mode) against kernel.run's fresh scratch every call, and the observation built on the
audit's candidate pairs against its own scan."""

import numpy as np
import pytest

pytest.importorskip("pettingzoo", reason="the envs extra: pip install 'mj-saferl[envs]'")

from mj_saferl.core import kernel
from mj_saferl.envs.core import EnvCore, env_config
from mj_saferl.experiments.episode import build_episode

# ten robots started 0.15 m apart in a 1 m box: random commands bring pairs within R and r
DENSE = dict(control_period=0.01, start_box=0.5, start_separation=0.15, duration=10.0)


@pytest.mark.parametrize(
    "dynamics, robots",
    [("integrator", 10), ("unicycle", 10), ("integrator", kernel.DENSE_MAX + 36)],  # the last: the grid's pairs
)
def test_kept_scratch_gives_the_fresh_scratch_episode(dynamics, robots):
    cfg = env_config(dynamics=dynamics, robots=robots, **{**DENSE, "start_box": 0.05 * robots})
    runs = [build_episode(cfg, external=True).run for _ in range(2)]
    X = kernel.loop_scratch(runs[1].st)
    rng = np.random.default_rng(5)
    lo = np.array([-cfg.vmax, -(cfg.turn_rate_max or cfg.vmax)])
    for k in range(300):
        u = rng.uniform(lo, -lo, size=(robots, 2))
        for i, run in enumerate(runs):
            run.u[:] = u * run.active[:, None]
            if i == 0:
                status = kernel.run(run.k + 1, run.mj_step, run.P, run.M, run.st, run.C, run.L)
            else:
                status = kernel.run_kept(run.k + 1, run.mj_step, run.P, run.M, run.st, run.C, run.L, X)
            assert status == kernel.RUNNING
    a, b = runs
    assert a.k == 300 and int(a.ist[kernel.NVIOL]) > 0  # pairs came within r: the audit had work
    assert np.array_equal(a.ist, b.ist) and np.array_equal(a.fst, b.fst)
    for name in kernel.Logs._fields:
        x, y = getattr(a.L, name), getattr(b.L, name)
        assert np.array_equal(x, y), name
    assert np.array_equal(a.st.p, b.st.p) and np.array_equal(a.st.active, b.st.active)


@pytest.mark.parametrize(
    "dynamics, robots, cost_margin",
    [("integrator", 10, 0.0), ("unicycle", 10, 0.0), ("integrator", 100, 0.0), ("integrator", 100, 2.0)],
)
def test_observation_on_the_audit_pairs_equals_its_own_scan(dynamics, robots, cost_margin):
    """After every step the observation (from the audit's candidate pairs when they cover the observation's
    radius) equals the one built on a scan of its own; cost_margin 2 m takes the radius beyond the audit's on the
    grid (the own scan then)."""
    cfg = env_config(dynamics=dynamics, robots=robots, **{**DENSE, "start_box": 0.05 * robots})
    core = EnvCore(cfg, neighbours=3, cost_margin=cost_margin)
    core.reset(seed=1)
    rng = np.random.default_rng(1)
    seen = 0
    for k in range(200):
        obs, _, _, _, _ = core.step(rng.uniform(core.action_low, -core.action_low, size=(robots, 2)))
        dmin = core.dmin.copy()
        seen += int(obs[:, core.obs_dim - 5 * core.K + 4 :: 5].sum())  # the neighbour rows' valid flags
        core._f_observe(core._S)  # the own scan's observation of the same state
        assert np.array_equal(obs, core._obs) and np.array_equal(dmin, core.dmin), k
        if not core._live:
            break
    assert seen > 0  # neighbours inside R: the rows had content


@pytest.mark.parametrize("dynamics", ["integrator", "unicycle"])
def test_calls_after_the_end_do_not_write_past_the_log(dynamics):
    """run_kept in external mode logs a row on each call at the end (FINISHED, without advancing): a caller that
    keeps calling filled the decimated log and then wrote past it (compiled code checks no bounds: heap
    corruption). The log now takes no more rows once full."""
    cfg = env_config(dynamics=dynamics, robots=4, **{**DENSE, "start_box": 0.6, "duration": 0.1})
    run = build_episode(cfg, external=True).run
    X = kernel.loop_scratch(run.st)
    statuses = []
    for _ in range(len(run.L.time) + 50):
        run.u[:] = 0.0
        statuses.append(kernel.run_kept(run.k + 1, run.mj_step, run.P, run.M, run.st, run.C, run.L, X))
    assert statuses[-1] == kernel.FINISHED and statuses.count(kernel.FINISHED) > len(run.L.time)
    assert int(run.ist[kernel.NLOG]) == len(run.L.time)
