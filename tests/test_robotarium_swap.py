"""Our cbf against an independent reference of the Robotarium's barrier certificates on its home swap
(scripts/robotarium_reference.py): the scenario, the joint (centralised, default) QP against the decentralised
split, the sensing rule, and the swap completed with the Robotarium's numbers in a plain Euler loop and with our
defaults (slow) in MuJoCo."""

import importlib.util
import warnings
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

pytest.importorskip("clarabel")

import mj_saferl
from mj_saferl.config import AssumptionWarning, ConfigError
from mj_saferl.methods import MethodSetup
from mj_saferl.methods.cbf import CbfMethod, CbfOptions
from mj_saferl.methods.planner import goal_velocity
from mj_saferl.safety.audit import swept_min_distance
from mj_saferl.scenarios import make_episode
from mj_saferl.scenarios.robotarium import ELLIPSE, ROBOTARIUM, SWAP_JITTER, points

_spec = importlib.util.spec_from_file_location(
    "robotarium_reference", Path(__file__).resolve().parents[1] / "scripts" / "robotarium_reference.py"
)
ref = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(ref)


def euler_swap(dynamics, seed, options, dt):
    """Our CbfMethod on the robotarium-swap episode of ``seed``, integrated exactly as commanded (unicycles leave
    on arrival, as in our episodes). Returns (time all arrived or None, smallest swept centre distance)."""
    cfg = ref.swap_config(dynamics, seed)
    ep = make_episode(cfg, 1)
    m = CbfMethod(
        MethodSetup(
            cfg,
            dynamics,
            ep.goals,
            ep.goal_headings,
            cfg.detection_radius,
            cfg.safety_distance,
            dt,
            cfg.vmax,
            cfg.turn_rate_max,
            ep.obstacles,
            CbfOptions(**options),
        )
    )
    p, th = ep.starts.copy(), None if ep.headings is None else ep.headings.copy()
    tol = cfg.goal_radius if dynamics == "unicycle" else cfg.reach_tolerance
    active, v, dmin = np.ones(len(p), bool), np.zeros_like(p), np.inf
    i, j = np.triu_indices(len(p), 1)
    for k in range(int(cfg.duration / dt)):
        arrived = np.linalg.norm(p - ep.goals, axis=1) <= tol
        if dynamics == "unicycle":
            active &= ~arrived
            if not active.any():
                return k * dt, dmin
        elif arrived.all():
            return k * dt, dmin
        u = np.where(active[:, None], m.control(k * dt, p, th, v, active), 0.0)
        if th is None:
            v = u
        else:
            v = u[:, :1] * np.column_stack([np.cos(th), np.sin(th)])
            th = th + dt * u[:, 1]
        pn = p + dt * v
        a = active[i] & active[j]
        dmin = min(dmin, float(np.min(swept_min_distance(p[i][a], pn[i][a], p[j][a], pn[j][a]), initial=np.inf)))
        p = pn
    return None, dmin


def test_layout_is_the_examples_ellipse_swap():
    cfg = ref.swap_config("integrator", 3)
    ep = make_episode(cfg, 1)
    th = 2 * np.pi * (2 * np.arange(10) + 1) / 20  # the example's p_theta for N = 10
    np.testing.assert_allclose(points(10), np.column_stack([ELLIPSE[0] * np.cos(th), ELLIPSE[1] * np.sin(th)]))
    np.testing.assert_allclose(ep.goals, -points(10))
    np.testing.assert_allclose(ep.goals[:5], points(10)[5:], atol=1e-12)  # even N: pairs swap places
    assert np.all(np.abs(ep.starts - points(10)) <= SWAP_JITTER)
    assert cfg.safety_distance == 0.11 and cfg.vmax == 0.2 and cfg.arena == [1.6, 1.0]
    for n in (2, 10, 32):  # Assumption 2.1 holds (N = 33 is refused) (2.4 does not: next test)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", AssumptionWarning)
            e = make_episode(ref.swap_config("integrator", 1, robots=n), 1)
        d = np.linalg.norm(e.starts[:, None] - e.starts[None], axis=-1)
        assert d[~np.eye(n, dtype=bool)].min() > cfg.safety_distance


def test_goals_within_R_warn_or_refuse():
    kw = {k: v for k, v in ROBOTARIUM.items() if k != "turn_rate_max"}
    with pytest.warns(AssumptionWarning, match="convergence guarantee does not apply"):
        mj_saferl.resolve(**kw)
    with pytest.raises(ConfigError, match=r"goals: robots \d+ and \d+ have goals 0.4\d+ apart"):
        mj_saferl.resolve(strict_assumptions=True, **kw)
    with pytest.raises(ConfigError, match=r"^robots: got 60, whose points on the 1 x 0.8 m ellipse are 0.0\d+ m apart"):
        mj_saferl.resolve(**{**kw, "robots": 60})


def _setup(goals, dynamics="integrator", vmax=1.0, R=1.0, **options):
    cfg = SimpleNamespace(vmax=vmax, turn_rate_max=None)
    tr = 4.0 if dynamics == "unicycle" else None
    return MethodSetup(
        cfg, dynamics, np.asarray(goals, float), None, R, 0.1, 0.002, vmax, tr, (), CbfOptions(**options)
    )


def test_joint_qp_meets_the_pair_rows_and_is_no_worse_than_the_split(rng):
    for trial in range(10):
        p = rng.uniform(-1.0, 1.0, (12, 2))
        keep = [0]
        for k in range(1, len(p)):
            if np.min(np.linalg.norm(p[keep] - p[k], axis=1)) > 0.15:
                keep.append(k)
        p = p[keep]
        goals = rng.uniform(-3, 3, (len(p), 2))
        joint, split = CbfMethod(_setup(goals)), CbfMethod(_setup(goals, joint=False))  # the default: joint
        uj = joint.control(0.0, p, None, np.zeros_like(p), np.ones(len(p), bool))
        us = split.control(0.0, p, None, np.zeros_like(p), np.ones(len(p), bool))
        assert np.all(np.linalg.norm(uj, axis=1) <= 1.0 + 1e-6)
        a, b = np.triu_indices(len(p), 1)
        d = p[a] - p[b]
        near = np.einsum("ij,ij->i", d, d) <= 1.0
        lhs = np.einsum("ij,ij->i", -2 * d, uj[a] - uj[b])[near]
        assert np.all(lhs <= joint.gamma * (np.einsum("ij,ij->i", d, d)[near] - joint.Ds**2) + 1e-6)
        # the split's feasible set lies inside the joint one: the joint optimum is at least as close to u_nom
        unom = goal_velocity(p, goals, 1.0, 1.0)
        assert np.sum((uj - unom) ** 2) <= np.sum((us - unom) ** 2) + 1e-6
        assert joint.summary()["joint_fallbacks"] == 0


def test_sensing_stays_within_R_or_is_refused():
    goals = np.zeros((2, 2))
    m = CbfMethod(_setup(goals, "unicycle", si_projection=0.05))
    assert m.summary()["pair_range"] == pytest.approx(0.9)  # planned points within R - 2 l: centres within R
    with pytest.raises(ConfigError, match=r"^detection_radius: got R = 1 m, but cbf leaves out pairs beyond"):
        CbfMethod(_setup(goals, vmax=3.0))  # 4 rho vmax = 12 > gamma (R^2 - D_s^2) = 9.9
    CbfMethod(_setup(goals, vmax=3.0, gamma=20.0))  # a larger gamma makes the left-out rows inactive


def test_option_errors_name_the_option():
    with pytest.raises(ValueError, match=r"^class_k: got 'quadratic', expected one of linear, cubic$"):
        CbfOptions(class_k="quadratic")
    with pytest.raises(ConfigError, match=r"^method.nominal_speed: got 2.0, expected at most vmax = 1 m/s$"):
        CbfMethod(_setup(np.zeros((2, 2)), nominal_speed=2.0))
    with pytest.raises(ConfigError, match=r"^method.barrier_distance: got 0.05, expected at least 2 \(r/2"):
        CbfMethod(_setup(np.zeros((2, 2)), barrier_distance=0.05))


def test_reference_and_our_cbf_with_its_numbers_agree_on_the_swap():
    # the reference (centralised QP, gamma h^3, octagon speed limit, its walls) and our cbf with the same
    # gain, alpha, D and nominal controller (disc speed limit, our arena walls), both at the Robotarium's 0.033 s
    cfg = ref.swap_config("integrator", 0)
    ep = make_episode(cfg, 1)
    r = ref.reference_run("integrator", ep.starts, ep.goals, None, cfg.duration, cfg.reach_tolerance)
    t, dmin = euler_swap("integrator", 0, ref.OURS["robotarium"]["integrator"], ref.TIME_STEP)
    assert r["all_reached"] and t is not None
    assert abs(t - r["time"]) <= 0.05 * r["time"], (t, r["time"])
    assert dmin > ref.SI["safety"] and r["min_swept_distance"] > ref.SI["safety"]


@pytest.mark.parametrize("dynamics", ["integrator", "unicycle"])
def test_default_cbf_completes_the_swap_where_the_split_deadlocks(dynamics):
    assert CbfOptions().joint  # the shipped default is the centralised QP (the Robotarium's form)
    t, dmin = euler_swap(dynamics, 1, ref.OURS["default"][dynamics], 0.01)
    assert t is not None and t < 30.0 and dmin > 0.11, (t, dmin)
    t, _ = euler_swap(dynamics, 1, ref.OURS["split"][dynamics], 0.01)
    assert t is None  # the decentralised split: robots meet at the centre and stop (documented, not a target)


@pytest.mark.slow
@pytest.mark.parametrize("dynamics", ["integrator", "unicycle"])
def test_episode_default_cbf_completes_the_robotarium_swap(dynamics):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", AssumptionWarning)
        out = ref.ours(dynamics, 0, "cbf", ref.OURS["default"][dynamics] or None)
    assert out["all_reached"] and out["time"] < 30.0, out
    assert out["violations"] == 0 and out["robot_contacts"] == 0 and out["obstacle_contacts"] == 0, out
