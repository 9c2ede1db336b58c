import numpy as np
import pytest

from mj_saferl.safety.audit import Auditor
from mj_saferl.safety.guard import SafetyGuard, check_step_size, solve_disc_qp, solve_speed_interval

R_SAFE, R_DET = 0.1, 1.0
T, TAU, DT = 0.05, 0.005, 0.001  # control period, servo lag, "physics" step of the test's own loop
VMAX = 3.0


def go_to_goal(p, goals, vmax):
    d = goals - p
    nrm = np.linalg.norm(d, axis=1, keepdims=True)
    return vmax * d / np.maximum(nrm, 1e-9) * np.minimum(1.0, nrm / 0.05)


def run_integrators(p0, goals, guard=None, measured=True, duration=1.5):
    """Explicit-Euler single integrators behind a first-order velocity servo, commands held for T."""
    p = np.array(p0, dtype=float)
    v = np.zeros_like(p)
    aud = Auditor(R_SAFE, R_DET)
    sampled = []
    for _ in range(int(round(duration / T))):
        u = go_to_goal(p, goals, VMAX)
        if guard is not None:
            u, _ = guard.filter(p, u, velocities=v if measured else None)
        sampled.append(np.linalg.norm(p[0] - p[1]))
        for _ in range(int(round(T / DT))):
            prev = p.copy()
            v = v + DT * (u - v) / TAU
            p = p + DT * v
            aud.update(0.0, prev, p)
    return aud.summary(), min(sampled)


def make_guard(**kw):
    return SafetyGuard(R_SAFE, R_DET, T, TAU, VMAX, timestep=DT, **kw)


@pytest.mark.parametrize("offset", [0.0, 0.03])
def test_fast_head_on_pair_tunnels_without_guard(offset):
    p0 = np.array([[-0.5, 0.0], [0.5, offset]])
    audit, sampled_min = run_integrators(p0, -3 * p0)
    assert audit["min_swept_distance"] <= R_SAFE  # they pass through each other...
    assert sampled_min > R_SAFE  # ...and the control-rate samples never show it


@pytest.mark.parametrize("offset", [0.0, 0.03])
@pytest.mark.parametrize("measured", [True, False])
def test_fast_head_on_pair_stays_apart_with_guard(offset, measured):
    p0 = np.array([[-0.5, 0.0], [0.5, offset]])
    guard = make_guard()
    audit, _ = run_integrators(p0, -3 * p0, guard, measured=measured)
    assert audit["violations"] == 0
    assert audit["min_swept_distance"] > R_SAFE
    assert guard.summary()["infeasible"] == 0


def test_guard_leaves_far_apart_robots_unchanged():
    guard = make_guard()
    p = np.array([[0.0, 0.0], [3.0, 0.0], [0.0, 3.0]])
    u = np.array([[1.0, 0.5], [-2.0, 0.0], [0.0, -2.9]])  # closing, but far outside R
    us, info = guard.filter(p, u)
    assert np.array_equal(us, u)
    assert info["modified"] == 0 and info["max_change"] == 0.0


def test_guard_leaves_separating_neighbours_unchanged():
    guard = make_guard()
    p = np.array([[0.0, 0.0], [0.3, 0.0]])
    u = np.array([[-1.0, 0.0], [1.0, 0.0]])
    us, info = guard.filter(p, u)
    assert np.array_equal(us, u) and info["modified"] == 0 and info["pairs"] == 1


def test_guard_bounds_speed():
    guard = make_guard()
    p = np.array([[0.0, 0.0], [5.0, 0.0]])
    u = np.array([[30.0, 40.0], [0.0, 1.0]])
    us, info = guard.filter(p, u)
    assert np.linalg.norm(us[0]) == pytest.approx(VMAX)
    np.testing.assert_allclose(us[0] / VMAX, [0.6, 0.8])
    assert info["clipped"] == 1 and info["constrained"] == 0


def test_guard_is_decentralised():
    """Robot 2 outside R of robot 0 never changes robot 0's output (it may change robot 1's)."""
    p = np.array([[0.0, 0.0], [0.25, 0.0], [1.6, 0.0]])
    u = np.array([[VMAX, 0.0], [-VMAX, 0.0], [-VMAX, 0.0]])
    outs = []
    for x2, y2, ux in [(1.6, 0.0, -VMAX), (1.2, 0.3, -1.0), (0.9, 0.9, 0.0), (-1.5, 0.0, 2.0)]:
        q = p.copy()
        q[2] = (x2, y2)
        assert np.linalg.norm(q[2] - q[0]) > R_DET
        uu = u.copy()
        uu[2] = (ux, 0.0)
        us, info = make_guard().filter(q, uu)
        assert info["constrained"] >= 2
        outs.append(us[0])
    for o in outs[1:]:
        np.testing.assert_array_equal(o, outs[0])


def test_inactive_robots_pass_through():
    p = np.array([[0.0, 0.0], [0.2, 0.0]])
    u = np.array([[VMAX, 0.0], [0.0, 0.0]])
    us, info = make_guard().filter(p, u, active=np.array([True, False]))
    assert np.array_equal(us, u) and info["pairs"] == 0


def test_disc_qp_matches_a_generic_solver():
    from scipy.optimize import minimize

    rng = np.random.default_rng(0)
    checked = 0
    for _ in range(60):
        m = int(rng.integers(1, 5))
        ang = rng.uniform(0, 2 * np.pi, m)
        A = np.column_stack([np.cos(ang), np.sin(ang)])
        c = rng.uniform(-2, 1.5, m)
        u0 = rng.uniform(-4, 4, 2)
        u, ok = solve_disc_qp(u0, A, c, VMAX)
        cons = [
            {"type": "ineq", "fun": lambda x, A=A, c=c: A @ x - c},
            {"type": "ineq", "fun": lambda x: VMAX**2 - x @ x},
        ]
        ref = minimize(
            lambda x: np.sum((x - u0) ** 2),
            np.zeros(2),
            constraints=cons,
            method="SLSQP",
            options={"ftol": 1e-12, "maxiter": 200},
        )
        if not ok:
            assert np.linalg.norm(u) <= VMAX + 1e-9
            continue
        assert np.all(A @ u - c >= -1e-7) and np.linalg.norm(u) <= VMAX + 1e-7
        if ref.success:
            assert np.sum((u - u0) ** 2) <= ref.fun + 1e-6
            checked += 1
    assert checked > 30


def test_speed_interval():
    v, ok = solve_speed_interval(2.0, np.array([1.0, -1.0]), np.array([-0.5, -1.0]), 3.0)
    assert ok and v == pytest.approx(1.0)  # v >= -0.5 and v <= 1
    v, ok = solve_speed_interval(2.0, np.array([1.0, -1.0]), np.array([1.0, 1.0]), 3.0)
    assert not ok and v == pytest.approx(0.0)  # v >= 1 and v <= -1: best slack at 0


def test_unicycle_head_on_pair_stops_short():
    guard = SafetyGuard(R_SAFE, R_DET, T, TAU, VMAX, dynamics="unicycle", turn_rate_max=2.0, timestep=DT)
    p = np.array([[-0.5, 0.0], [0.5, 0.0]])
    th = np.array([0.0, np.pi])
    v = np.zeros(2)
    aud = Auditor(R_SAFE, R_DET)
    for _ in range(30):
        u = np.array([[VMAX, 0.0], [VMAX, 0.0]])
        u, _ = guard.filter(p, u, headings=th)
        for _ in range(int(round(T / DT))):
            prev = p.copy()
            v = v + DT * (u[:, 0] - v) / TAU
            p = p + DT * v[:, None] * np.column_stack([np.cos(th), np.sin(th)])
            aud.update(0.0, prev, p)
    assert aud.summary()["violations"] == 0 and aud.summary()["min_swept_distance"] > R_SAFE


def test_check_step_size():
    assert check_step_size(0.1, 1.0, 0.002, 0.005, 2.0, timestep=0.002) is None
    assert check_step_size(R_SAFE, R_DET, T, TAU, VMAX, timestep=DT) is None
    why = check_step_size(0.1, 1.0, 0.05, 0.005, 10.0)
    assert why is not None and "2*vmax*(control_period + servo_lag)" in why and "1.1 m" in why
    assert "vmax" in check_step_size(0.1, 1.0, 0.05, 0.005, None)
    assert "margin" in check_step_size(0.1, 1.0, 0.002, 0.005, 2.0, margin=0.001, timestep=0.002)
    assert "turn_rate_max" in check_step_size(0.1, 1.0, 0.05, 0.005, 1.0, turn_rate_max=20.0)


def test_infeasible_fallback_maximises_the_smallest_slack():
    """Where the rows and the disc do not intersect, the answer is the LP's optimum max_u min_k (a_k.u - c_k) over
    the disc's inscribed polygon (an independent solver: scipy's HiGHS)."""
    from scipy.optimize import linprog

    from mj_saferl.core import guard_step

    rng = np.random.default_rng(3)
    S = guard_step.SIDES
    ang = 2 * np.pi * (np.arange(S) + 0.5) / S
    E = np.column_stack([np.cos(ang), np.sin(ang)])
    infeasible = 0
    for _ in range(200):
        m = int(rng.integers(2, 7))
        a = rng.uniform(0, 2 * np.pi, m)
        A = np.column_stack([np.cos(a), np.sin(a)])
        c = rng.uniform(0.0, VMAX, m)
        u, ok = solve_disc_qp(rng.uniform(-4, 4, 2), A, c, VMAX)
        if ok:
            continue
        infeasible += 1
        A_ub = np.vstack([np.column_stack([-A, np.ones(m)]), np.column_stack([E, np.zeros(S)])])
        b_ub = np.concatenate([-np.minimum(c, VMAX), np.full(S, VMAX * np.cos(np.pi / S))])
        ref = linprog([0.0, 0.0, -1.0], A_ub=A_ub, b_ub=b_ub, bounds=[(None, None)] * 3, method="highs")
        assert ref.status == 0
        assert np.min(A @ u - np.minimum(c, VMAX)) == pytest.approx(-ref.fun, abs=1e-9)
        assert np.all(E @ u <= VMAX * np.cos(np.pi / S) + 1e-9)
    assert infeasible > 50


@pytest.mark.parametrize(
    "kw",
    [
        dict(method="critic-sat", dynamics="integrator", scenario="antipodal", control_period=0.01),
        dict(method="critic+guard", dynamics="unicycle", turn_rate_max=4.0, duration=2.0),
        dict(method="critic-sat", dynamics="integrator", scenario="doorway", control_period=0.01, duration=4.0),
    ],
)
def test_guard_in_the_loop_is_the_python_guard(kw, monkeypatch):
    """kernel.run's guard (critic + guard without a Python method) gives the episode that SafetyGuard.filter from
    the Python loop gives, control step by control step (the last row aside: there the Python loop runs one more
    critic step before the kernel sees that every robot has arrived)."""
    import mj_saferl
    from mj_saferl.experiments import episode

    cfg = mj_saferl.resolve(**{"vmax": 1.0, "duration": 10.0, "end_when_reached": True, **kw})
    inside = mj_saferl.run_episode(cfg)
    build = episode.build_episode
    monkeypatch.setattr(episode, "build_episode", lambda cfg, reuse=False: build(cfg, external=True, reuse=reuse))
    outside = mj_saferl.run_episode(cfg)
    assert not episode.build_episode(cfg).run.P.guard.on  # the patched build: the Python loop filters
    a, b = inside.log, outside.log
    assert a["positions"].shape == b["positions"].shape
    np.testing.assert_array_equal(a["positions"], b["positions"])
    np.testing.assert_array_equal(a["controls"][:-1], b["controls"][:-1])
    si, so = inside.summary["guard"], outside.summary["guard"]
    assert si["modified"] == so["modified"] and si["constrained"] == so["constrained"]
    assert so["calls"] - si["calls"] in (0, 1) and si["calls"] > 0
