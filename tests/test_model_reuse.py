"""A campaign worker reuses the compiled MuJoCo scene across episodes of the same shape (Sim(..., reuse=True)):
the model must be the fresh build's, field for field, and the episode's summary and log bit-identical."""

import numpy as np
import pytest

import mj_saferl
from mj_saferl import sim as simmod
from mj_saferl.config import PAPER_CONTROLLER
from mj_saferl.experiments.episode import build_episode, run_episode

# the free camera's initial view (MuJoCo: "used to center the view of the free camera"; no effect on simulation),
# computed by MuJoCo's compiler from the bounding box and not rewritten on reuse
VIEW_ONLY = {"stat.center", "stat.extent"}


def _fields(m) -> dict:
    out = {}
    for obj, prefix in ((m, ""), (m.opt, "opt."), (m.stat, "stat."), (m.vis.global_, "vis.global.")):
        for name in dir(obj):
            if name.startswith("_"):
                continue
            try:
                v = getattr(obj, name)
            except Exception:
                continue
            if isinstance(v, (np.ndarray, float, int)):
                out[prefix + name] = np.array(v, copy=True)
    return out


def _strip(s: dict) -> dict:
    return {k: v for k, v in s.items() if "seconds" not in k}


@pytest.mark.parametrize(
    "dynamics, scenario", [("integrator", "paper"), ("unicycle", "antipodal"), ("integrator", "dense-random")]
)
def test_reused_scene_is_the_fresh_one(dynamics, scenario):
    simmod._MODELS.clear()
    # the critic without limits: within 3 s some unicycles arrive and leave the scene (at the default 1 m/s none does)
    base = dict(dynamics=dynamics, robots=8, scenario=scenario, duration=3.0, **PAPER_CONTROLLER)
    first = run_episode(mj_saferl.resolve(seed=1, **base), reuse=True)  # unicycles leave the scene: model written
    assert dynamics != "unicycle" or first.summary["reached"] > 0
    cfg = mj_saferl.resolve(seed=2, **base)
    reused, fresh = build_episode(cfg, reuse=True), build_episode(cfg)
    assert reused.sim.model is next(iter(simmod._MODELS.values())).model  # it did reuse
    a, b = _fields(reused.sim.model), _fields(fresh.sim.model)
    assert a.keys() == b.keys() and len(a) > 100
    differ = sorted(k for k in a if not np.array_equal(a[k], b[k]))
    assert set(differ) <= VIEW_ONLY, differ
    assert reused.sim.xml == fresh.sim.xml  # model.xml of a reused run is exact
    x, y = run_episode(cfg, reuse=True), run_episode(cfg)
    assert _strip(x.summary) == _strip(y.summary)
    assert x.log.keys() == y.log.keys() and all(np.array_equal(x.log[k], y.log[k]) for k in x.log)


def test_no_reuse_across_shapes_or_obstacles():
    simmod._MODELS.clear()
    run_episode(mj_saferl.resolve(robots=4, duration=0.1), reuse=True)
    b = build_episode(mj_saferl.resolve(robots=5, duration=0.1), reuse=True)
    assert len(simmod._MODELS) == 2 and b.sim.model is not next(iter(simmod._MODELS.values())).model
    assert (
        simmod._reuse_key(
            *build_episode(mj_saferl.resolve(scenario="doorway", robots=4, duration=0.1), reuse=True).sim._xml_args
        )
        is None
    )
