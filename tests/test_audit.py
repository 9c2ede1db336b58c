import numpy as np
import pytest

from mj_saferl.safety.audit import (
    Auditor,
    NonFiniteError,
    SafetyViolation,
    audit_trajectory,
    check_finite,
    swept_min_distance,
)


def test_swept_head_on_crossing_is_zero_at_midpoint():
    d, t = swept_min_distance([-1.0, 0.0], [1.0, 0.0], [1.0, 0.0], [-1.0, 0.0], return_t=True)
    assert d == pytest.approx(0.0, abs=1e-12)
    assert t == pytest.approx(0.5)


def test_swept_closed_forms():
    # offset crossing: closest 0.1 at t = 0.5
    assert swept_min_distance([-1, 0.05], [1, 0.05], [1, -0.05], [-1, -0.05]) == pytest.approx(0.1)
    # parallel motion keeps the distance; still robots give the plain distance
    assert swept_min_distance([0, 0], [1, 0], [0, 0.3], [1, 0.3]) == pytest.approx(0.3)
    assert swept_min_distance([0, 0], [0, 0], [0.3, 0.4], [0.3, 0.4]) == pytest.approx(0.5)
    # separating pair: closest at t = 0
    d, t = swept_min_distance([0, 0], [-1, 0], [0.5, 0], [1.5, 0], return_t=True)
    assert d == pytest.approx(0.5) and t == 0.0


def test_swept_vectorised_matches_dense_sampling():
    rng = np.random.default_rng(1)
    p0, p1, q0, q1 = (rng.uniform(-1, 1, size=(200, 2)) for _ in range(4))
    d = swept_min_distance(p0, p1, q0, q1)
    assert d.shape == (200,)
    t = np.linspace(0, 1, 20001)[:, None, None]
    brute = np.min(np.linalg.norm((p0 - q0) + t * ((p1 - p0) - (q1 - q0)), axis=-1), axis=0)
    assert np.all(d <= brute + 1e-12)
    np.testing.assert_allclose(d, brute, atol=1e-6)


def test_auditor_sees_a_pair_that_tunnels_between_samples():
    r = 0.1
    aud = Auditor(r, 1.0)
    prev = np.array([[-0.15, 0.0], [0.15, 0.0], [5.0, 5.0]])
    new = np.array([[0.15, 0.0], [-0.15, 0.0], [5.0, 5.0]])  # swapped: both samples 0.3 apart
    assert np.linalg.norm(prev[0] - prev[1]) > r and np.linalg.norm(new[0] - new[1]) > r
    n = aud.update(0.01, prev, new, np.ones(3, dtype=bool))
    assert n == 1
    s = aud.summary()
    assert s["violations"] == 1
    assert s["min_distance"] == pytest.approx(0.3)
    assert s["min_swept_distance"] == pytest.approx(0.0, abs=1e-12)
    assert s["first_violation"] == {
        "time": 0.01,
        "pair": [0, 1],
        "distance": pytest.approx(0.0, abs=1e-12),
        "kind": "swept",
    }


def test_auditor_stop_on_violation_raises_with_details():
    p = np.array([[0.0, 0.0], [0.3, 0.0], [0.35, 0.0]])  # pair (1, 2) 0.05 apart
    aud = Auditor(0.1, 1.0, stop_on_violation=True)
    with pytest.raises(SafetyViolation) as exc:
        aud.update(1.25, p, p, np.ones(3, dtype=bool))
    e = exc.value
    assert e.pair == (1, 2) and e.time == 1.25 and e.kind == "centre"
    assert e.distance == pytest.approx(0.05)
    msg = str(e)
    assert "1.25" in msg and "robots 1 and 2" in msg and "0.05" in msg and "centre" in msg


def test_auditor_ignores_inactive_robots_and_clean_steps():
    aud = Auditor(0.1, 1.0)
    p = np.array([[0.0, 0.0], [0.05, 0.0], [1.0, 0.0]])
    aud.update(0.0, p, p, np.array([True, False, True]))
    s = aud.summary()
    assert s["violations"] == 0 and s["first_violation"] is None
    assert s["min_distance"] == pytest.approx(1.0)


def test_auditor_kdtree_path_matches_dense():
    rng = np.random.default_rng(3)
    N = 300
    p0 = rng.uniform(-3, 3, size=(N, 2))
    p1 = p0 + rng.normal(0, 0.05, size=(N, 2))
    active = rng.random(N) > 0.1
    dense, tree = Auditor(0.1, 1.0, dense_limit=10_000), Auditor(0.1, 1.0, dense_limit=10)
    for aud in (dense, tree):
        aud.update(0.5, p0, p1, active)
    a, b = dense.summary(), tree.summary()
    assert a["violations"] == b["violations"] > 0
    assert a["min_distance"] == pytest.approx(b["min_distance"])
    assert a["min_swept_distance"] == pytest.approx(b["min_swept_distance"])
    assert a["first_violation"]["pair"] == b["first_violation"]["pair"]


def test_check_finite_names_robot_and_quantity():
    check_finite("control", np.zeros((3, 2)), 0.0)
    u = np.zeros((4, 2))
    u[2, 1] = np.nan
    with pytest.raises(NonFiniteError, match=r"control of robot 2 .* t = 0\.5 s"):
        check_finite("control", u, 0.5)
    W = np.zeros((3, 5))
    W[1, 0] = np.inf
    W[2, 3] = np.nan
    with pytest.raises(FloatingPointError, match=r"weights of robot 1 .*1 other robots"):
        check_finite("weights", W, 2.0)


def test_audit_trajectory_on_a_log():
    T = 11
    x = np.linspace(-0.5, 0.5, T)
    P = np.stack([np.column_stack([x, np.zeros(T)]), np.column_stack([-x, np.zeros(T)])], axis=1)
    s = audit_trajectory(P, 0.1, time=np.linspace(0, 1, T))
    assert s["violations"] > 0 and s["min_swept_distance"] == pytest.approx(0.0, abs=1e-12)


def test_auditor_over_many_steps_matches_brute_force():
    rng = np.random.default_rng(7)
    N, r = 8, 0.3
    P = np.cumsum(rng.normal(0, 0.08, size=(60, N, 2)), axis=0) + rng.uniform(-1, 1, size=(1, N, 2))
    aud = Auditor(r, 1.0)
    a, b = np.triu_indices(N, 1)
    brute_viol, brute_min, brute_c = 0, np.inf, np.linalg.norm(P[0, a] - P[0, b], axis=1).min()
    for k in range(1, len(P)):
        aud.update(k, P[k - 1], P[k])
        ds = np.minimum(
            swept_min_distance(P[k - 1, a], P[k, a], P[k - 1, b], P[k, b]), np.linalg.norm(P[k, a] - P[k, b], axis=1)
        )
        brute_viol += int(np.sum(ds <= r))
        brute_min = min(brute_min, ds.min())
        brute_c = min(brute_c, np.linalg.norm(P[k, a] - P[k, b], axis=1).min())
    s = aud.summary()
    assert s["violations"] == brute_viol > 0
    assert s["min_swept_distance"] == pytest.approx(brute_min)
    assert s["min_distance"] == pytest.approx(brute_c)


def test_neighbour_list_gives_the_grid_scan_pairs_at_every_step():
    """kernel.listed_pairs (the audit's Verlet list) returns exactly pairs_within's pairs and distances at
    every step of a random walk: slow steps (the list is reused), jumps (rebuilt), robots leaving and
    coming back (rebuilt), and more pairs than the list's first capacity."""
    from mj_saferl.core import kernel

    rng = np.random.default_rng(3)
    N, radius = 300, 1.0
    p = rng.uniform(0.0, 8.0, (N, 2))
    active = np.ones(N, dtype=bool)
    nl, ws, ws2 = kernel.neighbour_list(N), kernel.workspace(N), kernel.workspace(N)
    reused = 0
    for step in range(200):
        if step == 120:  # crowd them: far more pairs than 16 N
            p *= 0.25
        scale = 0.3 if step % 50 == 49 else 0.003
        p = p + rng.normal(0.0, scale, p.shape)
        if step % 37 == 5:
            active[rng.integers(0, N, 20)] = False
        if step % 37 == 20:
            active[:] = True
        built = nl[2].copy()
        (_, i1, j1, d1), c1, nl = kernel.listed_pairs(p, active, radius, nl, ws)
        reused += bool(np.array_equal(built, nl[2]))
        (_, i2, j2, d2), c2 = kernel.pairs_within(p, active, radius, False, ws2)
        got = sorted(zip(i1[:c1].tolist(), j1[:c1].tolist(), d1[:c1].tolist()))
        want = sorted(zip(i2[:c2].tolist(), j2[:c2].tolist(), d2[:c2].tolist()))
        assert got == want, step
    assert nl[4][0] > 16 * N  # the list grew
    assert 150 < reused < 200  # most steps reuse the list, some rebuild it
