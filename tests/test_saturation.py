"""The saturation-aware critic's terms (22s)/(23) and the gyroscopic term, against finite differences,
brute-force minimisation, the unsaturated terms as lambda -> inf, and symmetric swaps in MuJoCo."""

import numpy as np
import pytest
from scipy.integrate import quad

from mj_saferl.core import kernel as K
from mj_saferl.core.potential import potential_and_gradient
from mj_saferl.methods import CRITIC_SAT_DEFAULTS

ALPHA, F, MARGIN = 2.0, 0.1, 0.25
PAPER = K.params(alpha=ALPHA, F=F, stabiliser=True, margin=MARGIN)  # the unsaturated terms' constants


def U_channel(u, lam):
    """U(u) = 2 int_0^u lam atanh(v / lam) dv, by quadrature (the definition, not the closed form)."""
    return 2.0 * quad(lambda v: lam * np.arctanh(v / lam), 0.0, u)[0]


def int_terms(x, y, W, lam, u=(0.3, -0.2), stabiliser=True):
    sig, wd = np.zeros(3), np.zeros(3)
    e, m, ups = K.terms_integrator_sat(x, y, W, 0, lam, u[0], u[1], ALPHA, F, stabiliser, MARGIN, sig, wd)
    return e, m, ups, sig, wd


def uni_terms(z, W, lams, u=(0.3, -0.2), stabiliser=True):
    x, y, c, s, C, S = z
    sig, wd = np.zeros(10), np.zeros(10)
    e, m, ups = K.terms_unicycle_sat(
        x, y, c, s, C, S, W, 0, lams[0], lams[1], u[0], u[1], ALPHA, F, stabiliser, MARGIN, sig, wd
    )
    return e, m, ups, sig, wd


def random_unicycle_state(rng):
    th, thd = rng.uniform(-np.pi, np.pi, 2)
    x, y = rng.normal(size=2)
    C, S = np.cos(th), np.sin(th)
    return (x, y, C - np.cos(thd), S - np.sin(thd), C, S)


@pytest.mark.parametrize("lam", [0.3, 1.0, 4.0])
def test_integrator_saturated_control_minimises_the_hamiltonian(lam, rng):
    """u = -lam tanh(||a||/(2 lam)) a^ is the minimiser of U(||u||) + a.u on the disc, and e = ||z~||^2 + that
    minimum (22s); checked by quadrature of U's definition and a dense polar grid."""
    for _ in range(3):
        x, y = rng.normal(size=2) * lam  # ||a|| / (2 lam) of order 1: inside the saturating range
        W = rng.normal(size=(1, 3)) + np.array([[2.0, 0.0, 2.0]])
        a = np.array(K._grad2(W, 0, x, y))
        u = np.array(K._sat_radial(a[0], a[1], lam))
        assert np.linalg.norm(u) < lam
        H = lambda q: U_channel(np.linalg.norm(q), lam) + a @ q  # noqa: E731
        rho = np.linspace(0, lam * (1 - 1e-9), 400)[:, None]
        ang = np.linspace(-np.pi, np.pi, 721)[None, :]
        grid = np.stack([rho * np.cos(ang), rho * np.sin(ang)], -1).reshape(-1, 2)
        # radial cost in closed form for the grid; quadrature checks the closed form at the optimum
        nr = np.linalg.norm(grid, axis=1)
        Ug = 2 * lam * nr * np.arctanh(nr / lam) + lam**2 * np.log1p(-((nr / lam) ** 2))
        assert U_channel(np.linalg.norm(u), lam) == pytest.approx(
            2 * lam * np.linalg.norm(u) * np.arctanh(np.linalg.norm(u) / lam)
            + lam**2 * np.log1p(-((np.linalg.norm(u) / lam) ** 2)),
            rel=1e-7,
            abs=1e-12,
        )
        assert H(u) <= np.min(Ug + grid @ a) + 1e-9
        e = int_terms(x, y, W, lam)[0]
        assert e == pytest.approx(x * x + y * y + H(u), rel=1e-7, abs=1e-9)


@pytest.mark.parametrize("lams", [(1.0, 4.0), (0.5, 1.0)])
def test_unicycle_saturated_control_minimises_per_channel(lams, rng):
    for _ in range(3):
        z = random_unicycle_state(rng)
        W = rng.normal(size=(1, 10))
        g = K._grad4(W, 0, *z[:4])
        C, S = z[4], z[5]
        a = np.array([C * g[0] + S * g[1], C * g[3] - S * g[2]])
        u = np.array([K._sat1(a[0], lams[0]), K._sat1(a[1], lams[1])])
        hmin = 0.0
        for c in range(2):
            grid = np.linspace(-lams[c], lams[c], 20001)[1:-1]
            Hc = [U_channel(q, lams[c]) + a[c] * q for q in (u[c],)]
            Ug = 2 * lams[c] * grid * np.arctanh(grid / lams[c]) + lams[c] ** 2 * np.log1p(-((grid / lams[c]) ** 2))
            assert Hc[0] <= np.min(Ug + a[c] * grid) + 1e-9 and abs(u[c]) < lams[c]
            hmin += Hc[0]
        e = uni_terms(z, W, lams)[0]
        assert e == pytest.approx(sum(q * q for q in z[:4]) + hmin, rel=1e-7, abs=1e-9)


def fd(fun, W, h=1e-6):
    out = np.zeros(W.shape[1])
    for k in range(W.shape[1]):
        d = np.zeros_like(W)
        d[0, k] = h
        out[k] = (fun(W + d) - fun(W - d)) / (2 * h)
    return out


@pytest.mark.parametrize("lam", [0.5, 1.0, 3.0])
def test_integrator_sigma_and_stabiliser_against_finite_differences(lam, rng):
    for _ in range(4):
        x, y = rng.normal(size=2) * 1.5
        W = rng.normal(size=(1, 3)) + np.array([[1.0, 0.0, 1.0]])
        e, m, ups, sig, wd = int_terms(x, y, W, lam, u=(x, y))  # u along z~: the switch fires
        assert ups == 1.0
        np.testing.assert_allclose(sig, fd(lambda V: int_terms(x, y, V, lam)[0], W), rtol=1e-6, atol=1e-8)  # de/dW
        assert m == pytest.approx(1 + sig @ sig)
        wd_learn = -ALPHA * sig * e / m**2 - ALPHA * F * W[0]  # (23)
        np.testing.assert_allclose(int_terms(x, y, W, lam, stabiliser=False)[4], wd_learn, rtol=1e-12, atol=1e-14)
        # the stabiliser: W' += -alpha d(dK^T g u^(W))/dW, dK = 2 z~, u^ the saturated goal control

        def decay(V):
            u = K._sat_radial(*K._grad2(V, 0, x, y), lam)
            return 2 * x * u[0] + 2 * y * u[1]

        np.testing.assert_allclose(wd - wd_learn, -ALPHA * fd(decay, W), rtol=1e-6, atol=1e-8)


@pytest.mark.parametrize("lams", [(1.0, 4.0), (0.7, 2.0)])
def test_unicycle_sigma_and_stabiliser_against_finite_differences(lams, rng):
    for _ in range(4):
        z = random_unicycle_state(rng)
        x, y, c, s, C, S = z
        W = rng.normal(size=(1, 10))
        e, m, ups, sig, wd = uni_terms(
            z, W, lams, u=(1e3, 1e3) if (x * C + y * S) + (s * C - c * S) > 0 else (-1e3, -1e3)
        )
        np.testing.assert_allclose(sig, fd(lambda V: uni_terms(z, V, lams)[0], W), rtol=1e-6, atol=1e-8)
        wd_learn = -ALPHA * sig * e / m**2 - ALPHA * F * W[0]
        assert ups == 1.0

        def decay(V):
            g = K._grad4(V, 0, x, y, c, s)
            v, w = K._sat1(C * g[0] + S * g[1], lams[0]), K._sat1(C * g[3] - S * g[2], lams[1])
            return 2 * ((x * C + y * S) * v + (s * C - c * S) * w)

        np.testing.assert_allclose(wd - wd_learn, -ALPHA * fd(decay, W), rtol=1e-6, atol=1e-8)


def test_saturated_terms_tend_to_the_papers_as_lambda_grows(rng):
    for _ in range(5):
        x, y = rng.normal(size=2)
        W = rng.normal(size=(1, 3))
        u = rng.normal(size=2)
        ref_s, ref_w = np.zeros(3), np.zeros(3)
        ref = K.terms_integrator(x, y, W, 0, u[0], u[1], PAPER, ref_s, ref_w)
        for lam, tol in ((1e3, 1e-5), (1e5, 1e-9)):
            e, m, ups, sig, wd = int_terms(x, y, W, lam, u=u)
            np.testing.assert_allclose([e, m, ups], ref, rtol=tol, atol=tol)
            np.testing.assert_allclose(sig, ref_s, rtol=tol, atol=tol)
            np.testing.assert_allclose(wd, ref_w, rtol=tol, atol=tol)
        assert int_terms(x, y, W, np.inf, u=u)[0] == pytest.approx(ref[0], rel=1e-14)
        gv = rng.normal(size=2)
        np.testing.assert_allclose(
            K._control2_sat(W, 0, x, y, gv[0], gv[1], 1e6, 0.0),
            K._control2(W, 0, x, y, gv[0], gv[1]),
            rtol=1e-9,
            atol=1e-12,
        )
        z = random_unicycle_state(rng)
        W4 = rng.normal(size=(1, 10))
        ref_s, ref_w = np.zeros(10), np.zeros(10)
        ref = K.terms_unicycle(*z, W4, 0, u[0], u[1], PAPER, ref_s, ref_w)
        e, m, ups, sig, wd = uni_terms(z, W4, (1e5, 1e5), u=u)
        np.testing.assert_allclose([e, m, ups], ref, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(sig, ref_s, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(wd, ref_w, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(
            K._control4_sat(W4, 0, *z, gv[0], gv[1], 1e6, 1e6, 0.0),
            K._control4(W4, 0, *z, gv[0], gv[1]),
            rtol=1e-9,
            atol=1e-12,
        )


def test_saturated_commands_stay_in_their_bounds(rng):
    for _ in range(200):
        x, y = rng.normal(size=2) * 10
        W = rng.normal(size=(1, 3)) * 10
        gv = rng.normal(size=2) * 10 ** rng.uniform(-3, 6)
        lam, k = rng.uniform(0.1, 3), rng.uniform(0, 3)
        u = K._control2_sat(W, 0, x, y, gv[0], gv[1], lam, k)
        assert np.hypot(*u) <= lam * (1 + 1e-12)
        z = random_unicycle_state(rng)
        v, w = K._control4_sat(rng.normal(size=(1, 10)) * 10, 0, *z, gv[0], gv[1], lam, 2 * lam, k)
        assert abs(v) <= lam and abs(w) <= 2 * lam


def random_team(rng, N, R=1.0, r=0.1):
    """N positions with every pair farther than r apart, packed so that many pairs are within R."""
    p = []
    while len(p) < N:
        q = rng.uniform(-0.5, 0.5, 2) * np.sqrt(N)
        if all(np.linalg.norm(q - o) > 1.5 * r for o in p):
            p.append(q)
    return np.array(p)


@pytest.mark.parametrize("lam", [np.inf, 1.0, 0.3])
def test_gyroscopic_term_leaves_the_total_potential_derivative_unchanged(lam, rng):
    """d/dt sum_{pairs} V_ij = sum_i dV_ii/dp_i . u_i: the same with and without u_rot (round-off)."""
    R, r = 1.0, 0.1
    acted = 0
    for trial in range(20):
        N = int(rng.integers(2, 12))
        p = random_team(rng, N)
        while np.min(np.linalg.norm(p[:, None] - p[None], axis=2) + 9 * np.eye(N)) > 0.9 * R:
            p = random_team(rng, N)
        goals = rng.normal(size=(N, 2)) * 3
        W = rng.normal(size=(N, 3)) + np.array([1.0, 0.0, 1.0])
        _, G = potential_and_gradient(p, R, r)
        assert np.any(G != 0)
        k = rng.uniform(0.1, 3.0)
        u0 = np.array([K._control2_sat(W, i, *(p[i] - goals[i]), *G[i], lam, 0.0) for i in range(N)])
        for gate in (False, True):  # the fixed-sense term, and critic-sat's gated one
            u1 = np.array([K._control2_sat(W, i, *(p[i] - goals[i]), *G[i], lam, k, gate) for i in range(N)])
            change = np.max(np.abs(u1 - u0))
            if not gate:
                assert change > 1e-3  # the term acts ...
            acted += change > 1e-3
            dV0, dV1 = np.einsum("ij,ij->", G, u0), np.einsum("ij,ij->", G, u1)
            scale = np.einsum("ij,ij->i", np.abs(G), np.abs(u1)).sum()
            assert abs(dV1 - dV0) <= 1e-12 * scale  # ... and adds nothing to dV/dt
        rot = np.array([K.rotation2(*G[i], lam, k) for i in range(N)])
        np.testing.assert_allclose(np.einsum("ij,ij->i", G, rot), 0.0, atol=1e-12 * np.abs(G).max() * np.abs(rot).max())
        if lam == np.inf:  # the u_rot = -k J G
            np.testing.assert_allclose(rot, -k * G @ np.array([[0.0, -1.0], [1.0, 0.0]]).T, rtol=1e-15)
    assert acted > 25  # all 20 ungated and some of the gated teams


# -- symmetric swaps in MuJoCo: the plain critic stalls, the gyroscopic term resolves them ------------------

SWAP = dict(
    dynamics="integrator", vmax=1.0, control_period=0.01, duration=40.0, end_when_reached=True, stop_on_violation=True
)


def swap_config(n, **kw):
    import mj_saferl

    if n == 2:
        starts, goals = [[-2.0, 0.0], [2.0, 0.0]], [[2.0, 0.0], [-2.0, 0.0]]
    else:
        starts = [[2.0, 2.0], [-2.0, 2.0], [-2.0, -2.0], [2.0, -2.0]]
        goals = [[-2.0, -2.0], [2.0, -2.0], [2.0, 2.0], [-2.0, 2.0]]
    kw = {"method": "critic", **kw}  # the plain critic unless told (the default is critic-sat)
    return mj_saferl.resolve(robots=n, starts=starts, goals=goals, **SWAP, **kw)


@pytest.mark.parametrize("n", [2, 4])
def test_gyroscopic_term_resolves_symmetric_swaps_the_critic_deadlocks_in(n):
    import mj_saferl
    from mj_saferl.experiments.metrics import deadlock

    # the paper's learning law (the extrapolated default resolves these swaps too: 2 and 4 robots arrive in 6.5 s)
    plain = mj_saferl.run_episode(swap_config(n, learning="paper"))
    assert plain.summary["reached"] == 0 and plain.summary["collision_free"]
    assert deadlock(plain.log, plain.config, np.asarray(plain.config.goals))[0]
    for cfg in (swap_config(n, rotation_gain=0.5, learning="paper"), swap_config(n, method="critic-sat")):
        res = mj_saferl.run_episode(cfg)
        assert res.summary["all_reached"] and res.summary["collision_free"], (cfg.method, res.summary["reached"])
        assert res.summary["sim_seconds"] < 20.0
        speeds = np.linalg.norm(res.log["controls"], axis=2)
        assert speeds.max() <= cfg.vmax * (1 + 1e-6)  # bounded commands never exceed their limit


def test_unicycle_saturated_commands_within_limits_in_the_log():
    import mj_saferl

    cfg = mj_saferl.resolve(
        dynamics="unicycle",
        robots=6,
        scenario="antipodal",
        method="critic-sat",
        vmax=1.0,
        turn_rate_max=4.0,
        control_period=0.01,
        duration=5.0,
    )
    res = mj_saferl.run_episode(cfg)
    u = res.log["controls"]
    assert np.abs(u[..., 0]).max() <= 1.0 * (1 + 1e-6) and np.abs(u[..., 1]).max() <= 4.0 * (1 + 1e-6)
    assert np.abs(u[..., 1]).max() > 0.5 and res.summary["collision_free"]


def test_roundabout_yields_but_never_cancels_the_goal_pull():
    """The jam measured on dense-random seed 0 (integrator, Q = 25 I): the goal lies left of the neighbours,
    the fixed-sense roundabout pushes right and cancels the saturated goal pull (u = 0, a stable standoff).
    critic-sat's roundabout (rotation_gate's cos phi, bounded by ROT_YIELD) slows the robot but keeps at least
    (1 - ROT_YIELD) of its saturated control along itself, so it goes round on its goal's side."""
    W = np.array([[16.18, 16.38, 32.96]])
    # z~ solving dphi^T W = a_goal = (-78.18, -194.23) for this W
    A = np.array([[2 * W[0, 0], W[0, 1]], [W[0, 1], 2 * W[0, 2]]])
    z = np.linalg.solve(A, [-78.18, -194.23])
    G = (66.6, -3.93)
    stuck = K._control2_sat(W, 0, *z, *G, 1.0, 0.5, False)
    us = np.array(K._control2_sat(W, 0, *z, *G, 1.0, 0.0))  # the saturated (21), no roundabout
    free = np.array(K._control2_sat(W, 0, *z, *G, 1.0, 0.5, True))
    assert np.hypot(*stuck) < 1e-3 and np.hypot(*us) > 0.99
    assert (1.0 - K.ROT_YIELD) * (us @ us) * (1 - 1e-12) <= free @ us < us @ us  # it yields, it does not stop
    d = -np.array(K._grad2(W, 0, *z))
    assert np.dot(free, d) > 0  # towards the goal's side
    assert abs(np.dot(free, G) - np.dot(us, G)) < 1e-9 * np.hypot(*G)
    # the share of the goal direction that runs into the neighbours: whole head-on, none away from them, and
    # (since round 3) not faded on the goal's side (round 2's fade: _rotation_share with low = 0)
    assert K.rotation_gate(1.0, 0.0, 5.0, 0.0) == 1.0 and K.rotation_gate(-1.0, 0.0, 5.0, 0.0) == 0.0
    np.testing.assert_allclose([K.rotation_gate(1.0, -1.0, 5.0, 0.0), K.rotation_gate(1.0, 1.0, 5.0, 0.0)], 0.5**0.5)


def test_mirror_image_pair_does_not_slide_along_the_bisector():
    """The crossing's slow cells of round 2: an eastbound robot A and a northbound robot B, mirror images in the
    diagonal, meet; repulsion and goal pulls balance across the diagonal and both run along it at full speed.
    Round 2's gate faded A's roundabout to 0 (its goal lies left of B) and B's runs forward, which a saturated
    control cannot add: the commands stayed mirror images (a slide). Now A yields along the diagonal, B does
    not, so the pair separates along it; dV/dt is unchanged for both."""
    W = np.array([[5.0, 0.0, 5.0], [5.0, 0.0, 5.0]])  # sqrt(q) ||z~||^2, q = 25
    p = np.array([[-0.30, -0.18], [-0.18, -0.30]])  # A above the diagonal, B its mirror image, 0.17 m apart
    goals = np.array([[4.0, -0.18], [-0.18, 4.0]])
    _, G = potential_and_gradient(p, 0.2, 0.1)  # critic-sat's range of (10) for integrators
    z = p - goals
    us = np.array([K._control2_sat(W, i, *z[i], *G[i], 1.0, 0.0) for i in range(2)])
    u = np.array([K._control2_sat(W, i, *z[i], *G[i], 1.0, 1.0) for i in range(2)])
    mirror = np.array([[0.0, 1.0], [1.0, 0.0]])
    np.testing.assert_allclose(us[1], mirror @ us[0], atol=1e-12)  # the saturated (21): mirror images
    d = [-np.array(K._grad2(W, i, *z[i])) for i in range(2)]
    assert K._rotation_share(*d[0], *G[0], K.ROT_FADE, 0.0) == 0.0  # round 2's gate: A had no roundabout
    diag = np.array([1.0, 1.0]) / 2**0.5
    assert np.linalg.norm(u[1] - us[1]) < 1e-3  # B: the forward roundabout does not fit the disc
    assert us[0] @ diag > 0.9  # both run along the diagonal near full speed ...
    assert u[0] @ diag < us[0] @ diag - 0.3 and u[1] @ diag > us[1] @ diag - 1e-3  # ... and A yields
    np.testing.assert_allclose(np.einsum("ij,ij->i", G, u), np.einsum("ij,ij->i", G, us), rtol=1e-12)
    # in MuJoCo: the pair crosses at the origin and both go straight (8 m at 1 m/s)
    import mj_saferl
    from mj_saferl.experiments.metrics import path_length

    cfg = mj_saferl.resolve(
        robots=2, starts=[[-4.0, 0.0], [0.0, -4.0]], goals=[[4.0, 0.0], [0.0, 4.0]], method="critic-sat", **SWAP
    )
    res = mj_saferl.run_episode(cfg)
    assert res.summary["all_reached"] and res.summary["collision_free"] and res.summary["sim_seconds"] < 9.0
    assert np.all(path_length(res.log) < 8.1)


def test_unicycle_roundabout_turns_to_the_goal_side_where_the_gate_would_stop():
    """The head-on standoff measured on dense-random seed 103 (tuning seeds): a unicycle facing its goal with
    a neighbour ahead and slightly right. Round 2's integrator gate faded the right turn to 0 there (the goal
    lies left of the neighbour) and a unicycle has no tangential goal pull to slide past (v = omega = 0 logged);
    rotation_side turns it left, to its goal's side, and leaves v (hence dV/dt = v h . G) as it was."""
    p, th, goal, nbr = np.array([0.30, 0.26]), -0.07, np.array([1.93, 0.15]), np.array([0.82, -0.07])
    _, g = potential_and_gradient(np.array([p, nbr]), 1.0, 0.1)
    G = g[0]
    W = np.zeros((1, 10))
    a, b = np.triu_indices(4)
    W[0] = 5.0 * (a == b)  # sqrt(q) ||z~||^2, q = 25
    C, S = np.cos(th), np.sin(th)
    bearing = (goal - p) / np.linalg.norm(goal - p)
    z = (p[0] - goal[0], p[1] - goal[1], C - bearing[0], S - bearing[1], C, S)
    d = -np.array(K._grad4(W, 0, *z[:4])[:2])  # the critic's goal direction
    assert K._rotation_share(*d, *G, K.ROT_FADE, 0.0) == 0.0  # round 2's integrator gate: no turn
    assert K.rotation_side(*d, *G) < -0.5  # signed: turn left
    v0, w0 = K._control4_sat(W, 0, *z, *G, 1.0, 4.0, 0.0)
    v, w = K._control4_sat(W, 0, *z, *G, 1.0, 4.0, 2.0)
    assert w - w0 > 1.0 and abs(w) <= 4.0 and v == v0
    # a neighbour dead ahead with the goal straight behind it: the common right turn, whole
    assert K.rotation_side(1.0, 0.0, 5.0, 0.0) == 1.0 and K.rotation_side(-1.0, 0.0, 5.0, 0.0) == 0.0
    assert K.rotation_side(1.0, -1.0, 5.0, 0.0) > 0.7 and K.rotation_side(1.0, 1.0, 5.0, 0.0) < -0.7


def test_repulsion_radius_sets_the_range_of_10_and_nothing_else():
    """repulsion_radius R_rep <= R: a pair 0.7 m apart feels (10) with R = 1 and not with R_rep = 0.5; the
    potential with R_rep is (10) with R replaced by R_rep; the Config refuses R_rep outside (r, R]."""
    import mj_saferl
    from mj_saferl.config import ConfigError

    p = np.array([[0.0, 0.0], [0.7, 0.0], [0.0, 0.3]])
    for R_rep in (None, 0.5):
        P = K.params(R=1.0, r=0.1, repulsion_radius=R_rep)
        st = K.robot_state(goals=np.zeros((3, 2)), W=np.zeros((3, 3)), p=p.copy())
        assert K.critic_step(P, st, K.counters(), K.workspace(3)) == K.RUNNING
        Rr = 1.0 if R_rep is None else R_rep
        d2 = ((p[:, None] - p[None]) ** 2).sum(-1) + np.diag([9.0] * 3)  # (no self pair)
        V = np.where(d2 < Rr**2, ((d2 - Rr**2) / (d2 - 0.01)) ** 2, 0.0).sum(1)  # (10), R_rep for R, by hand
        np.testing.assert_allclose(st.V, V, rtol=1e-12)
        np.testing.assert_allclose(st.gV, potential_and_gradient(p, Rr, 0.1)[1], rtol=1e-12, atol=1e-12)
        assert (V[1] > 0) == (R_rep is None) and V[2] > 0
    for bad in (0.05, 1.5):
        with pytest.raises(ConfigError, match="repulsion_radius: got"):
            mj_saferl.resolve(repulsion_radius=bad)


def test_unicycle_roundabout_drives_round_a_neighbour_its_goal_lies_behind():
    """The standoff measured on blocks seed 108 (tuning seeds, round 4): a unicycle whose goal lies straight
    behind a neighbour turns (the roundabout) until its heading is across G = dV_ii/dp; there the goal's pull and
    (10) balance along the line and the saturated (21) gives v = 0 (two robots 0.21 m apart for 45 s). The
    roundabout's drive moves it forward along the right tangent -J G^ (ROT_DRIVE x vmax), which runs across G
    (dV/dt = v h . G = 0 here); it does not act with the heading into G beyond ROT_DRIVE_SLACK, along the left
    tangent, or when the goal lies away from the neighbours."""
    W = np.zeros((1, 10))
    a, b = np.triu_indices(4)
    W[0] = 5.0 * (a == b)  # sqrt(q) ||z~||^2, q = 25
    p, goal, nbr = np.zeros(2), np.array([4.0, 0.0]), np.array([0.22, 0.0])
    R_rep = CRITIC_SAT_DEFAULTS["unicycle"]["repulsion_radius"]  # critic-sat's range of (10) for unicycles
    G = potential_and_gradient(np.array([p, nbr]), R_rep, 0.1)[1][0]
    assert G[0] > 10.0 and G[1] == 0.0  # the neighbour dead ahead of the goal direction

    def command(th, k, goal=goal):
        C, S = np.cos(th), np.sin(th)
        bearing = (goal - p) / np.linalg.norm(goal - p)
        z = (p[0] - goal[0], p[1] - goal[1], C - bearing[0], S - bearing[1], C, S)
        return np.array(K._control4_sat(W, 0, *z, *G, 1.0, 4.0, k)), np.array([C, S])

    (v0, w0), h = command(-np.pi / 2, 0.0)  # heading across G, the right tangent: (21) alone stands still
    assert abs(v0) < 1e-12
    (v, w), _ = command(-np.pi / 2, 2.0)
    assert v == pytest.approx(K.ROT_DRIVE * 1.0) and abs(v * (h @ G)) < 1e-9 * np.hypot(*G)
    assert w == pytest.approx(w0)  # the turn: the roundabout's term is 0 with h . G = 0, the goal turn as (21)
    edge = np.arccos(K.ROT_DRIVE_SLACK)  # the angle from G at which h . G^ = ROT_DRIVE_SLACK
    assert command(-(edge + 0.02), 2.0)[0][0] > command(-(edge + 0.02), 0.0)[0][0] + 0.4  # a little into G: driven
    for th, goal_ in ((-(edge - 0.02), goal), (-np.pi / 3, goal), (np.pi / 2, goal), (-np.pi / 2, -goal)):
        # heading into G beyond the slack / 30 deg into G / along the left tangent / goal away from it: no drive
        assert command(th, 2.0, goal_)[0][0] == command(th, 0.0, goal_)[0][0]


def test_unicycle_mirror_pair_abeam_the_reversed_one_yields():
    """The slide measured on N = 50 crossing seed 100 (tuning seeds, R_rep = 0.5 m, round 5): an eastbound and a
    northbound unicycle, mirror images in the diagonal, side by side 0.24 m apart heading along it. Each one's
    turn holds the other abeam (the eastbound one, whose goal lies beyond the neighbour on its right, turns with the
    reversed sense, rotation_side < 0), so both slid on at 1 m/s for 8 s. The yield: the reversed one slows by
    ROT_YIELD_V x |side| while the neighbour is within ROT_ABEAM of its beam; the other's command, both turn rates
    and the sign of every v h . G are unchanged, and nothing yields with the neighbour ahead."""
    W = np.zeros((1, 10))
    a, b = np.triu_indices(4)
    W[0] = 5.0 * (a == b)  # sqrt(q) ||z~||^2, q = 25
    R_rep = CRITIC_SAT_DEFAULTS["unicycle"]["repulsion_radius"]
    th, n = np.pi / 4, np.array([-1.0, 1.0]) / np.sqrt(2.0)  # heading along the diagonal; its left normal
    pA, pB = 0.12 * n, -0.12 * n  # A (eastbound) on the left of the line, B (northbound) on its right
    gA, gB = np.array([20.0, pA[1]]), np.array([pB[0], 20.0])  # B and its goal: A's mirror images
    G = potential_and_gradient(np.array([pA, pB]), R_rep, 0.1)[1]
    C, S = np.cos(th), np.sin(th)

    def command(p, goal, G_, k, heading=(C, S)):
        C_, S_ = heading
        bearing = (goal - p) / np.linalg.norm(goal - p)
        z = (p[0] - goal[0], p[1] - goal[1], C_ - bearing[0], S_ - bearing[1], C_, S_)
        d = -np.array(K._grad4(W, 0, *z[:4])[:2])  # the critic's goal direction
        return np.array(K._control4_sat(W, 0, *z, *G_, 1.0, 4.0, k)), K.rotation_side(*d, *G_)

    (vA0, wA0), _ = command(pA, gA, G[0], 0.0)
    (vB0, wB0), _ = command(pB, gB, G[1], 0.0)
    assert vA0 == pytest.approx(vB0, rel=1e-12) and wA0 == pytest.approx(-wB0, rel=1e-12)  # mirror images
    (vA, wA), qA = command(pA, gA, G[0], 2.0)
    (vB, wB), qB = command(pB, gB, G[1], 2.0)
    h = np.array([C, S])
    assert qA < 0.0 < qB and abs(h @ G[0]) <= K.ROT_ABEAM * np.hypot(*G[0])  # A: reversed, its neighbour abeam
    tang = h @ np.array([G[1][1], -G[1][0]]) / np.hypot(*G[1])  # B heads along its right tangent: the drive
    assert tang == pytest.approx(1.0) and vB == pytest.approx(min(1.0, vB0 + qB * K.ROT_DRIVE * tang), rel=1e-12)
    assert vA == pytest.approx(vA0 * (1.0 + K.ROT_YIELD_V * qA), rel=1e-12) and vA < 0.9 * vB  # A yields, B goes on
    assert wA == pytest.approx(-wB, rel=1e-12)  # the turns stay mirror images
    assert np.sign(vA * (h @ G[0])) == np.sign(vA0 * (h @ G[0]))  # dV/dt's sign kept, its size smaller
    # the neighbour dead ahead (heading straight at B): no yield, the reversed turn alone (as round 4)
    hd = (pB - pA) / np.linalg.norm(pB - pA)
    (v1, _), q1 = command(pA, gA, G[0], 2.0, heading=hd)
    (v0, _), _ = command(pA, gA, G[0], 0.0, heading=hd)
    assert q1 < 0.0 and v1 == v0


def test_critic_sat_unicycle_starts_from_the_noise_free_optimum():
    """critic-sat's W^(0) for unicycles is sqrt(q) x the weights of ||z~||^2 without the paper's N(0, 0.1^2)
    (round 4): the noise's heading-position cross weights times a position error of tens of metres outweigh the
    heading weights (a1 = 2 W_cc sin(th - th_d) + O(W_xs x~)), so a robot far from its goal held a heading tens of
    degrees off its bearing (N = 50 crossing seed 100: one robot 62 deg off for 18 s, the makespan 56 s against
    ORCA's 40 s). The setting beats the robot type's default but not the user's."""
    import mj_saferl

    kw = dict(dynamics="unicycle", method="critic-sat", vmax=1.0, turn_rate_max=4.0, control_period=0.01)
    assert mj_saferl.resolve(**kw).weight_init_std == 0.0
    assert mj_saferl.resolve(**kw, weight_init_std=0.1).weight_init_std == 0.1
    assert mj_saferl.resolve(dynamics="unicycle", method="critic").weight_init_std == 0.1  # the paper's critic
    # a lone robot 40 m from its goal, after 4 s: on its bearing (0.29 deg off); with the paper's noise (seeds
    # 0-3, measured) 1.5 / 23.7 / 48.4 / 10.3 deg off, with omega ~ 0
    lone = dict(robots=1, starts=[[-40.0, 0.0]], goals=[[0.0, 0.0]], headings=[1.2], duration=4.0, seed=2, **kw)
    off = {}
    for std in (None, 0.1):
        cfg = mj_saferl.resolve(**lone, **({} if std is None else {"weight_init_std": std}))
        res = mj_saferl.run_episode(cfg)
        p, th = res.log["positions"][-1, 0], res.log["headings"][-1, 0]
        bearing = np.arctan2(-p[1], -p[0])
        off[std] = abs(np.degrees(np.angle(np.exp(1j * (th - bearing)))))
    assert off[None] < 1.0 and off[0.1] > 20.0, off


def test_the_roundabout_at_obstacles_takes_the_goals_side_and_keeps_dV_dt():
    # kernel.obstacle_sense2 on robots beside a wall's end (0, -0.41), R_o = 0.3 m: where the obstacle dominates G
    # and the common sense -k J G points away from the goal's side it reverses the sense, else it leaves u alone;
    # G . u and ||u|| <= lam hold either way
    from mj_saferl.core.obstacles import Obstacle, pack

    O = pack((Obstacle("segment", a=(0.0, -6.0), b=(0.0, -0.41)),), 0.1, 1.0, sense=0.3)
    p = np.array([[-0.16, -0.18], [-0.16, -0.18], [-0.16, -0.18], [3.0, 3.0]])
    goals = np.array([[3.6, -1.575], [-3.0, -1.0], [3.6, -1.575], [4.0, 3.0]])  # right, left of the end; a free robot
    W = np.tile([5.0, 0.0, 5.0], (4, 1))
    V, gV = np.zeros(4), np.zeros((4, 2))
    from mj_saferl.core.obstacles import obstacle_potential

    obstacle_potential(
        p,
        np.ones(4, bool),
        O.sense,
        O.kind,
        O.geo,
        O.safe,
        O.origin,
        O.h,
        O.gx,
        O.gy,
        O.start,
        O.items,
        V,
        gV,
        np.empty(2),
    )
    gV[2] += (-30.0, 0.0)  # robot 2: a neighbour's term outweighs the obstacle's (|G_o| = 5.9 here)
    z = p - goals
    common = np.array([K._control2_sat(W, i, z[i, 0], z[i, 1], gV[i, 0], gV[i, 1], 1.0, 1.0) for i in range(4)])
    u = common.copy()
    z6 = np.zeros((4, 6))
    z6[:, :2] = z
    K.obstacle_sense2(
        W,
        p,
        np.ones(4, bool),
        gV,
        z6,
        O.sense,
        O.kind,
        O.geo,
        O.safe,
        O.origin,
        O.h,
        O.gx,
        O.gy,
        O.start,
        O.items,
        1.0,
        1.0,
        u,
    )
    rev = K._control2_sat(W, 0, z[0, 0], z[0, 1], gV[0, 0], gV[0, 1], 1.0, -1.0)
    assert np.allclose(u[0], rev) and not np.allclose(u[0], common[0], atol=1e-3)  # reversed: the goal's side
    d0 = -np.array(K._grad2(W, 0, z[0, 0], z[0, 1]))
    assert d0 @ (rev - common[0]) > 0.0  # toward where the critic's goal direction points
    assert np.array_equal(u[1:], common[1:])  # goal on the common sense's side / neighbours dominate / no obstacle
    for i in range(4):
        assert (
            np.isclose(gV[i] @ u[i], gV[i] @ common[i], rtol=1e-12, atol=1e-12) and np.linalg.norm(u[i]) <= 1.0 + 1e-12
        )


def all_pairs(p):
    """Every pair of the team as critic_step's candidate list (pi, pj, pd, cnt)."""
    i, j = np.triu_indices(len(p), 1)
    return i, j, np.linalg.norm(p[i] - p[j], axis=1), len(i)


def test_anticipation_turns_a_predicted_conflict_right_at_unchanged_speed():
    """steer2 (critic-sat's anticipation, integrator): a head-on pair 0.8 m apart closing at 2 m/s, predicted to
    meet in 0.4 s with miss 0 < D = 0.2 m, both turn right (clockwise) by D / (2 ||u|| t) = 0.25 rad at their speed;
    a receding pair, a pair that misses by more than D, a robot on which (10) acts (gV != 0) and a pair beyond R are
    left alone, and the turn is capped at STEER_MAX."""
    p = np.array([[-0.4, 0.0], [0.4, 0.0]])
    u = np.array([[1.0, 0.0], [-1.0, 0.0]])
    out = u.copy()
    K.steer2(p, np.ones(2, bool), *all_pairs(p), 1.0, 0.2, np.zeros((2, 2)), out)
    b = 0.2 / (2 * 1.0 * 0.4)
    np.testing.assert_allclose(out, [[np.cos(b), -np.sin(b)], [-np.cos(b), np.sin(b)]], rtol=1e-12)
    for q, v, gV, R in (
        (p, -u, np.zeros((2, 2)), 1.0),  # receding
        (p + [[0.0, 0.25], [0.0, 0.0]], u, np.zeros((2, 2)), 1.0),  # misses by 0.25 m > D
        (p, u, np.array([[0.0, 0.0], [3.0, 0.0]]), 1.0),  # (10) acts on robot 1: only robot 0 turns
        (p * 2, u, np.zeros((2, 2)), 1.0),  # 1.6 m apart: not sensed within R
    ):
        out = v.copy()
        K.steer2(q, np.ones(2, bool), *all_pairs(q), R, 0.2, gV, out)
        if gV.any():
            np.testing.assert_allclose(out[0], [np.cos(b), -np.sin(b)], rtol=1e-12)
            np.testing.assert_array_equal(out[1], v[1])
        else:
            np.testing.assert_array_equal(out, v)
    q = np.array([[-0.04, 0.0], [0.04, 0.0]]) * 3  # 0.24 m apart, meeting in 0.12 s: 0.83 rad, capped
    out = u.copy()
    K.steer2(q, np.ones(2, bool), *all_pairs(q), 1.0, 0.2, np.zeros((2, 2)), out)
    np.testing.assert_allclose(out[0], [np.cos(K.STEER_MAX), -np.sin(K.STEER_MAX)], rtol=1e-12)


def test_anticipation_keeps_speeds_and_the_total_potential_derivative(rng):
    """On random teams: steer2 changes directions only (every ||u_i|| as before) and only of robots with
    dV_ii/dp_i = 0, so sum_i dV_ii/dp_i . u_i (the derivative of the total potential (10), R_rep = 0.2 m) is
    unchanged exactly."""
    turned = 0
    for trial in range(20):
        N = int(rng.integers(3, 12))
        p = random_team(rng, N)
        _, G = potential_and_gradient(p, 0.2, 0.1)
        u = rng.normal(size=(N, 2))
        u /= np.maximum(1.0, np.linalg.norm(u, axis=1))[:, None]
        out = u.copy()
        K.steer2(p, np.ones(N, bool), *all_pairs(p), 1.0, 0.2, G, out)
        moved = np.any(out != u, axis=1)
        turned += moved.sum()
        assert not np.any(moved & np.any(G != 0, axis=1))
        np.testing.assert_allclose(np.linalg.norm(out, axis=1), np.linalg.norm(u, axis=1), rtol=1e-12)
        assert np.einsum("ij,ij->", G, out) == np.einsum("ij,ij->", G, u)
    assert turned > 10


def unslid(p, goals, k=1.0, lam=1.0):
    """critic-sat's commands of a team without obstacles before and after unslide2 (W = the optimum's 5 ||z~||^2,
    R_rep = 0.2 m): (G, u_s the saturated (21), u with the roundabout, out after unslide2)."""
    N = len(p)
    W = np.tile([5.0, 0.0, 5.0], (N, 1))
    _, G = potential_and_gradient(p, 0.2, 0.1)
    z = p - goals
    us = np.array([K._control2_sat(W, i, *z[i], *G[i], lam, 0.0) for i in range(N)])
    u = np.array([K._control2_sat(W, i, *z[i], *G[i], lam, k) for i in range(N)])
    z6 = np.zeros((N, 6))
    z6[:, :2] = z
    out = u.copy()
    K.unslide2(p, np.ones(N, bool), *all_pairs(p), 0.2, G, W, z6, lam, out)
    return G, us, u, out


def heading(p, d, dist):
    d = np.asarray(d, float)
    return np.asarray(p, float) + dist * d / np.linalg.norm(d)


def test_slide_behind_a_neighbour_that_drives_away_drops_the_roundabout():
    """N = 50 paper seed 100, t = 13.2 s (docs/saturation.md, round 6): robot 20 (goal west-north-west) 0.17 m
    south-east of robot 15 (goal north, away from 20: no roundabout of its own). 20's roundabout carries it round
    in front of 15 and cancels the tangential u_s,20 - u_15 that would take it behind; unslide2 drops it
    (u_20 = u_s,20) and leaves 15 alone; dV_ii/dp_i . u_i unchanged."""
    p = np.array([[-0.68, 2.45], [-0.80, 2.57]])
    goals = np.array([heading(p[0], (-0.88, 0.48), 10.08), heading(p[1], (-0.29, 0.96), 9.25)])
    G, us, u, out = unslid(p, goals)
    n = (p[1] - p[0]) / np.linalg.norm(p[1] - p[0])
    Jn = np.array([-n[1], n[0]])
    assert np.linalg.norm(u[0] - us[0]) > 0.1 and (u[0] - us[0]) @ Jn < 0  # 20's roundabout: against +J n
    assert np.array_equal(u[1], us[1])  # 15: no roundabout (its goal points away from 20)
    assert (us[0] - u[1]) @ Jn >= K.SLIDE_PASS  # without it, 20 goes round 15 the other way
    np.testing.assert_array_equal(out, [us[0], u[1]])
    np.testing.assert_allclose(np.einsum("ij,ij->i", G, out), np.einsum("ij,ij->i", G, u), rtol=1e-12)


def test_convoy_rear_robot_falls_back_on_the_perpendicular_to_G():
    """N = 50 paper seed 102, t = 5.6 s: robots 49 (goal east) and 5 (goal east-north-east, 0.16 m south-west of
    49) ran side by side at (0.97, 0.25) for 7 s, the saturated (21) of both the same (the repulsion turns each
    by half the angle between their goals). unslide2: the one behind (5: 49 ahead of it and driving away) slows
    along the perpendicular to its G, to (1 - ROT_YIELD) of u_s along itself, inside the disc; 49 unchanged,
    dV_ii/dp_i . u_i unchanged."""
    p = np.array([[-4.28, -1.13], [-4.31, -1.29]])
    goals = np.array([heading(p[0], (1.0, -0.05), 16.14), heading(p[1], (0.87, 0.49), 16.25)])
    G, us, u, out = unslid(p, goals)
    assert np.linalg.norm(u[1] - u[0]) < K.SLIDE_PASS  # a convoy
    n = (p[0] - p[1]) / np.linalg.norm(p[0] - p[1])
    assert n @ u[0] > 0.0 and n @ us[1] > 0.0  # 49 ahead of 5 and driving away from it
    np.testing.assert_array_equal(out[0], u[0])
    np.testing.assert_allclose(out[1] @ us[1], (1.0 - K.ROT_YIELD) * us[1] @ us[1], rtol=1e-12)
    assert np.linalg.norm(out[1]) <= 1.0 + 1e-12 and np.linalg.norm(out[1]) < 0.9
    np.testing.assert_allclose(G[1] @ out[1], G[1] @ u[1], rtol=1e-12)


def test_unslide_keeps_the_disc_and_the_total_potential_derivative(rng):
    """On random teams (R_rep = 0.2 m, many pairs within it): unslide2 changes only robots on which (10) acts,
    keeps every ||u_i|| <= lam, and leaves sum_i dV_ii/dp_i . u_i unchanged to round-off."""
    changed = 0
    for trial in range(30):
        N = int(rng.integers(2, 10))
        p = []
        while len(p) < N:  # packed so that most pairs are within R_rep, every one farther than r
            q = rng.uniform(-0.15, 0.15, 2) * np.sqrt(N)
            if all(np.linalg.norm(q - o) > 0.11 for o in p):
                p.append(q)
        p = np.array(p)
        goals = p + rng.normal(size=(N, 2)) * 4
        lam = float(rng.choice([1.0, 0.5]))
        G, us, u, out = unslid(p, goals, lam=lam)
        moved = np.any(out != u, axis=1)
        changed += moved.sum()
        assert not np.any(moved & np.all(G == 0, axis=1))
        assert np.all(np.linalg.norm(out, axis=1) <= lam * (1 + 1e-12))
        scale = np.einsum("ij,ij->i", np.abs(G), np.abs(out)).sum()
        assert abs(np.einsum("ij,ij->", G, out) - np.einsum("ij,ij->", G, u)) <= 1e-12 * scale
    assert changed > 5


def test_anticipation_widens_a_pairs_miss_on_its_own_side():
    """steer2: two robots on converging courses (commands 30 deg apart) predicted to miss by 0.11 m
    (> STEER_SIDE x D, D = 0.2 m) each turn away from where the other will be, so the predicted miss of the
    turned commands is larger (both clockwise, the dead-centre rule, would narrow it); speeds unchanged. A head-on
    pair offset by 0.1 m turns left (counter-clockwise) when each has the other on its right (N = 50 paper seed
    104, robots 39 and 17: both turning right crossed them over into (10)'s range), right when on its left."""
    p = np.array([[0.0, 0.0], [0.12, -0.9]])  # 0.91 m apart: sensed within R = 1 m
    u = np.array([[1.0, 0.0], [np.cos(np.pi / 6), np.sin(np.pi / 6)]])

    def miss(v):
        dx, dv = p[1] - p[0], v[1] - v[0]
        tc = -(dx @ dv) / (dv @ dv)
        return tc, np.linalg.norm(dx + tc * dv)

    tc, m0 = miss(u)
    assert 0.0 < tc <= K.STEER_HORIZON and K.STEER_SIDE * 0.2 < m0 < 0.2
    out = u.copy()
    K.steer2(p, np.ones(2, bool), *all_pairs(p), 1.0, 0.2, np.zeros((2, 2)), out)
    assert miss(out)[1] > m0
    cross = u[:, 0] * out[:, 1] - u[:, 1] * out[:, 0]  # > 0: turned counter-clockwise
    assert np.all(cross > 0.0)  # here both to the left: the side the pair already misses on, not clockwise
    cw = u.copy()  # the head-on rule (both clockwise by the same angles) would have narrowed the miss
    b = np.arcsin(cross)
    for a in range(2):
        c, s_ = np.cos(b[a]), np.sin(b[a])
        cw[a] = [c * u[a, 0] + s_ * u[a, 1], -s_ * u[a, 0] + c * u[a, 1]]
    assert miss(cw)[1] < m0
    np.testing.assert_allclose(np.linalg.norm(out, axis=1), 1.0, rtol=1e-12)
    for off, sense in ((-0.1, 1.0), (0.1, -1.0)):  # the other on the right: left (ccw, +); on the left: right
        q = np.array([[-0.4, 0.0], [0.4, off]])
        v = np.array([[1.0, 0.0], [-1.0, 0.0]])
        out = v.copy()
        K.steer2(q, np.ones(2, bool), *all_pairs(q), 1.0, 0.2, np.zeros((2, 2)), out)
        assert np.all(sense * (v[:, 0] * out[:, 1] - v[:, 1] * out[:, 0]) > 0.0)
        np.testing.assert_allclose(np.linalg.norm(out, axis=1), 1.0, rtol=1e-12)
