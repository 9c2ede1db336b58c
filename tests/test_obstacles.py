"""Obstacles: geometry against finite differences and dense sampling, the static grid, parsing errors."""

import numpy as np
import pytest

from mj_saferl.core import obstacles as ob

SHAPES = [
    ob.Obstacle("disc", centre=(0.3, -0.2), radius=0.5),
    ob.Obstacle("box", centre=(-0.4, 0.7), half_sizes=(0.6, 0.25), yaw=0.7),
    ob.Obstacle("box", centre=(1.0, 1.0), half_sizes=(0.2, 0.9), yaw=0.0),
    ob.Obstacle("segment", a=(-1.0, -1.0), b=(1.5, 0.5), thickness=0.1),
]


def _packed(o):
    P = ob.pack((o,), 0.1, 1.0)
    return P.kind[0], P.geo[0]


@pytest.mark.parametrize("o", SHAPES, ids=lambda o: o.kind)
def test_distance_gradient_matches_finite_differences(o):
    kind, g = _packed(o)
    rng = np.random.default_rng(0)
    h = 1e-6
    checked = 0
    for p in rng.uniform(-2.5, 2.5, size=(400, 2)):
        d, nx, ny = ob.surface_distance(kind, g, p[0], p[1])
        dxp = ob.surface_distance(kind, g, p[0] + h, p[1])[0]
        dxm = ob.surface_distance(kind, g, p[0] - h, p[1])[0]
        dyp = ob.surface_distance(kind, g, p[0], p[1] + h)[0]
        dym = ob.surface_distance(kind, g, p[0], p[1] - h)[0]
        fd = np.array([dxp - dxm, dyp - dym]) / (2 * h)
        if abs(np.linalg.norm(fd) - 1.0) > 1e-3:  # on a ridge of the distance (medial axis): no gradient
            continue
        np.testing.assert_allclose([nx, ny], fd, atol=1e-5)
        assert abs(np.hypot(nx, ny) - 1.0) < 1e-12
        checked += 1
    assert checked > 350


@pytest.mark.parametrize("o", SHAPES, ids=lambda o: o.kind)
def test_distance_is_the_exact_surface_distance(o):
    # sample the surface densely; outside points: d = min distance to the samples; inside: d < 0
    kind, g = _packed(o)
    t = np.linspace(0, 1, 4001)
    if o.kind == "disc":
        ang = 2 * np.pi * t
        surf = np.column_stack([o.centre[0] + o.radius * np.cos(ang), o.centre[1] + o.radius * np.sin(ang)])
    elif o.kind == "box":
        hx, hy = o.half_sizes
        per = np.concatenate(
            [
                np.column_stack([-hx + 2 * hx * t, -hy + 0 * t]),
                np.column_stack([hx + 0 * t, -hy + 2 * hy * t]),
                np.column_stack([hx - 2 * hx * t, hy + 0 * t]),
                np.column_stack([-hx + 0 * t, hy - 2 * hy * t]),
            ]
        )
        c, s = np.cos(o.yaw), np.sin(o.yaw)
        surf = per @ np.array([[c, s], [-s, c]]) + o.centre
    else:  # a capsule: |distance to the axis - half thickness|, the axis sampled densely
        a, b = np.array(o.a), np.array(o.b)
        surf = None
        axis = a + np.outer(t, b - a)
    rng = np.random.default_rng(1)
    for p in rng.uniform(-2.5, 2.5, size=(200, 2)):
        d = ob.surface_distance(kind, g, p[0], p[1])[0]
        if surf is None:
            ref = abs(np.min(np.linalg.norm(axis - p, axis=1)) - o.thickness / 2)
        else:
            ref = np.min(np.linalg.norm(surf - p, axis=1))
        assert abs(abs(d) - ref) < 2e-3, (p, d, ref)


@pytest.mark.parametrize("o", SHAPES, ids=lambda o: o.kind)
def test_swept_distance_is_the_minimum_along_the_step(o):
    kind, g = _packed(o)
    rng = np.random.default_rng(2)
    s = np.linspace(0, 1, 2001)
    for _ in range(300):
        p0 = rng.uniform(-2.5, 2.5, 2)
        p1 = p0 + rng.normal(0, 0.8, 2)
        dense = min(ob.surface_distance(kind, g, *(p0 + si * (p1 - p0)))[0] for si in s)
        sw = ob.swept_distance(kind, g, p0[0], p0[1], p1[0], p1[1])
        if dense > 0:
            assert abs(sw - dense) < 2e-3, (p0, p1, sw, dense)
        else:
            assert sw <= 1e-9  # the step enters the obstacle: reported as <= 0


def test_grid_lists_every_obstacle_within_reach():
    rng = np.random.default_rng(3)
    obs = tuple(
        ob.Obstacle("box", centre=tuple(rng.uniform(-10, 10, 2)), half_sizes=(0.3, 0.5), yaw=float(rng.uniform(0, 3)))
        for _ in range(60)
    )
    P = ob.pack(obs, 0.1, 1.0)
    for p in rng.uniform(-12, 12, size=(2000, 2)):
        a, b = ob.cell_range(p[0], p[1], P.origin, P.h, P.gx, P.gy, P.start)
        listed = set(P.items[a:b].tolist())
        near = {k for k in range(len(obs)) if ob.surface_distance(P.kind[k], P.geo[k], p[0], p[1])[0] <= 1.0}
        assert near <= listed
    assert P.items.size < 60 * P.gx * P.gy / 4  # the lists are local, not every obstacle everywhere


def test_obstacle_potential_is_10_on_the_surface_distance_and_its_gradient():
    o = ob.Obstacle("box", centre=(0.0, 0.0), half_sizes=(0.5, 0.2), yaw=0.3)
    P = ob.pack((o,), 0.1, 1.0)
    R = 1.0

    def V(p):
        Vv, gV = np.zeros(1), np.zeros((1, 2))
        k = ob.obstacle_potential(
            np.array([p]),
            np.ones(1, bool),
            R,
            P.kind,
            P.geo,
            P.safe,
            P.origin,
            P.h,
            P.gx,
            P.gy,
            P.start,
            P.items,
            Vv,
            gV,
            np.zeros(2),
        )
        assert k == -1
        return Vv[0], gV[0]

    p = np.array([0.3, 0.55])
    d = ob.distance(o, p)[0]
    v, g = V(p)
    assert v == pytest.approx(((d * d - R * R) / (d * d - 0.01)) ** 2)
    h = 1e-6
    fd = [(V(p + e)[0] - V(p - e)[0]) / (2 * h) for e in (np.array([h, 0]), np.array([0, h]))]
    np.testing.assert_allclose(g, fd, rtol=1e-5)
    assert V(np.array([0.0, 1.5]))[0] == 0.0  # d = 1.3 > R: not sensed
    bad = np.zeros(2)
    k = ob.obstacle_potential(
        np.array([[0.0, 0.25]]),
        np.ones(1, bool),
        R,
        P.kind,
        P.geo,
        P.safe,
        P.origin,
        P.h,
        P.gx,
        P.gy,
        P.start,
        P.items,
        np.zeros(1),
        np.zeros((1, 2)),
        bad,
    )
    assert k == 0 and bad[0] == 0 and bad[1] == pytest.approx(ob.distance(o, [0.0, 0.25])[0]) and bad[1] < 0.1


def test_audit_catches_a_tunnel_through_a_thin_wall():
    wall = ob.Obstacle("segment", a=(0.0, -1.0), b=(0.0, 1.0), thickness=0.02)
    P = ob.pack((wall,), 0.1, 1.0)
    ost, ofs = ob.counters()
    p0, p1 = np.array([[-0.5, 0.0]]), np.array([[0.5, 0.0]])  # both samples 0.49 m from the surface
    n = ob.audit_obstacles(
        p0,
        p1,
        np.ones(1, bool),
        P.kind,
        P.geo,
        P.safe,
        P.origin,
        P.h,
        P.gx,
        P.gy,
        P.start,
        P.items,
        P.reach,
        ost,
        ofs,
        0.002,
    )
    assert n == 1 and ost[2] == 0 and ost[4] == 1  # a swept violation, robot 0
    assert ofs[0] == pytest.approx(0.49) and ofs[1] < 0


@pytest.mark.parametrize(
    "bad,msg",
    [
        ([{"kind": "circle"}], r"obstacles\[0\]\.kind: got 'circle'"),
        ([{"kind": "disc", "centre": [0, 0]}], r"obstacles\[0\]: missing 'radius'"),
        ([{"kind": "disc", "centre": [0, 0], "radius": -1}], r"obstacles\[0\]\.radius: got -1, expected > 0"),
        (
            [{"kind": "box", "centre": [0, 0], "half_sizes": [1, 0]}],
            r"half_sizes: got \[1\.0, 0\.0\], expected both > 0",
        ),
        ([{"kind": "segment", "a": [0, 0], "b": [0, 0]}], r"a = b"),
        ([{"kind": "disc", "centre": [0, 0], "radius": 1, "size": 2}], r"unknown key 'size'"),
        ("wall", r"expected a list of tables"),
    ],
)
def test_parse_errors_name_the_field(bad, msg):
    with pytest.raises(ob.ObstacleError, match=msg):
        ob.parse(bad)


def _turn(p, th, goals, u, k=2.0, lam_w=4.0, R=1.0, active=None):
    P = ob.pack((ob.Obstacle("segment", a=(-2.0, 0.0), b=(2.0, 0.0)),), 0.1, R)
    u = np.array(u, dtype=float)
    act = np.ones(len(u), bool) if active is None else np.asarray(active)
    ob.obstacle_turn(
        np.array(p, dtype=float),
        np.array(th, dtype=float),
        np.array(goals, dtype=float),
        act,
        R,
        P.kind,
        P.geo,
        P.safe,
        P.origin,
        P.h,
        P.gx,
        P.gy,
        P.start,
        P.items,
        k,
        lam_w,
        ob.TURN_FADE,
        u,
    )
    return u


def test_obstacle_turn_turns_a_heading_that_runs_into_the_barrier_toward_the_goal_side_tangent():
    # robots 0.3 m above a wall along y = 0 (its barrier's gradient points down, into the wall)
    p = [[0.0, 0.3]] * 6
    east, west = [5.0, 0.3], [-5.0, 0.3]
    th = [-0.2, np.pi + 0.2, 0.2, np.pi - 0.2, -np.pi / 2 + 0.3, -0.2]  # tilted down, up, steeply down, down
    goals = [east, west, east, west, east, west]
    u = _turn(p, th, goals, [[0.7, 0.5]] * 6)
    assert np.all(u[:, 0] == 0.7)  # the forward speed of (21) is never touched
    assert u[0, 1] > 0.5 and u[1, 1] < 0.5  # east, tilted down: turn left (up); west, tilted down: turn right
    assert u[2, 1] == 0.5 and u[3, 1] == 0.5  # heading away from the wall: nothing
    assert u[4, 1] == pytest.approx(4.0)  # steeply into it: the full turn, clipped to lam_w = 4 rad/s
    assert u[5, 1] < 0.5  # leaning east but the goal is west: turn right, through the wall's normal, to the west
    ahead = _turn(p[:2], [-np.pi / 2 + 0.1, -np.pi / 2 - 0.1], [[0.0, -5.0]] * 2, [[0.7, 0.0]] * 2)
    assert ahead[0, 1] > 0.0 and ahead[1, 1] < 0.0  # goal straight behind the wall: the side the heading leans to
    far = _turn([[0.0, 1.5]], [-0.2], [east], [[0.7, 0.5]])  # the wall beyond R: not sensed
    off = _turn(p[:1], th[:1], [east], [[0.7, 0.5]], active=[False])  # an inactive row
    assert far[0, 1] == 0.5 and off[0, 1] == 0.5
    unb = _turn(p[:1], th[:1], [east], [[0.7, 0.0]], k=1.0, lam_w=np.inf)  # no turn limit: k fade |G_o|
    assert unb[0, 1] > 4.0


def test_unicycle_roundabout_among_obstacles_keeps_the_side_the_heading_passes_on():
    """kernel.rotation_side_held (critic-sat unicycles in scenes with obstacles): rotation_side's sense faded over
    a sine of ROT_FADE_HELD instead of ROT_FADE, and where it fades the rest of the share goes to the side the
    heading already passes the neighbours on; elsewhere it is rotation_side. The case of warehouse seed 91 (a
    head-on pair, each heading along its goal, the goal left of the other robot by a sine of ROT_FADE):
    rotation_side gives ~0 (the pair stood 0.3 m apart, u ~ 0, to the cap), the held side a full left turn."""
    from mj_saferl.core import kernel as K

    eps, eps_h = K.ROT_FADE_HELD, K.ROT_FADE
    G = np.array([10.0, 0.0])  # the neighbour along +x

    def unit(a):
        return np.array([np.cos(a), np.sin(a)])

    zero, seed91 = np.arcsin(eps), np.arcsin(K.ROT_FADE)  # the goal this far left of G: the fades' zeros
    for beta in (-0.6, -0.2, 0.0, 0.3, 1.0):  # any heading
        h = unit(beta)
        for alpha in (0.0, -0.4, np.arcsin(2.0 * K.ROT_FADE)):  # the goal behind G, right of it, far left
            d = unit(alpha)
            assert K.rotation_side_held(*d, *G, *h) == pytest.approx(K.rotation_side(*d, *G), abs=1e-15)
        d = unit(zero)
        held = K.rotation_side_held(*d, *G, *h)
        side = np.clip(-np.sin(beta) / eps_h, -1.0, 1.0)  # G right of h (beta > 0): turn left (< 0)
        assert held == pytest.approx(np.cos(zero) * side, abs=1e-12)
        assert K.rotation_side(*d, *G) > 0.8  # rotation_side still turns right here
        # a pair that is the other's half-turn image computes the same share
        assert K.rotation_side_held(*-d, *-G, *-h) == pytest.approx(held, abs=1e-15)
        d = unit(seed91)
        assert abs(K.rotation_side(*d, *G)) < 1e-12
        assert K.rotation_side_held(*d, *G, *h) == pytest.approx(-np.cos(seed91))  # the goal's side, whole
    half = unit(np.arcsin(0.5 * eps))  # half-way into the fade: m = 1/2, the heading's side takes the other half
    assert K.rotation_side_held(*half, *G, *unit(0.0)) == pytest.approx(0.5 * np.cos(np.arcsin(0.5 * eps)))
    assert K.rotation_side_held(*half, *G, *unit(-0.5)) == pytest.approx(np.cos(np.arcsin(0.5 * eps)))
    assert K.rotation_side_held(*half, *G, *unit(0.5)) == pytest.approx(0.0, abs=1e-12)
    assert K.rotation_side_held(*unit(0.0), *np.zeros(2), *unit(0.0)) == 0.0  # no neighbour: no turn

    # in (21): the seed-91 geometry, the heading along the goal; only the turn rate changes
    W = np.zeros((1, 10))
    a, b = np.triu_indices(4)
    W[0] = 5.0 * (a == b)  # sqrt(q) ||z~||^2, q = 25
    goal, h = 4.0 * unit(seed91), unit(seed91)
    z = (-goal[0], -goal[1], 0.0, 0.0, h[0], h[1])  # at the origin, heading at the goal
    v0, w0 = K._control4_sat(W, 0, *z, *G, 1.0, 4.0, 0.0)
    v_free, w_free = K._control4_sat(W, 0, *z, *G, 1.0, 4.0, 2.0)  # no obstacles: rotation_side, ~0
    v_obs, w_obs = K._control4_sat(W, 0, *z, *G, 1.0, 4.0, 2.0, True, False)  # among obstacles: held
    assert abs(w_free - w0) < 1e-9 and w_obs - w0 > 3.0 and w_obs <= 4.0  # a left turn off the neighbour
    assert v_obs == v_free == v0 > 0.0  # v (hence dV/dt = v h . G) is (21)'s


def test_the_head_on_pair_of_warehouse_seed_91_passes():
    """Robots 2 and 5 of warehouse seed 91 (N = 10) from their state at t = 2.5 s, alone: crossing the gap between
    two shelves on the same diagonal in opposite directions, they met head-on in the keep-left arrangement. With
    rotation_side (main at 6a5ad87, the rule applied by hand in Python) the two stood 0.29 m apart with 0 of 2 home
    at 20 s; with rotation_side_held both are home in under 10 s."""
    import mj_saferl

    cfg = mj_saferl.resolve(
        dynamics="unicycle",
        scenario="warehouse",
        robots=2,
        method="critic-sat",
        vmax=1.0,
        duration=20.0,
        control_period=0.01,
        end_when_reached=True,
        starts=[[2.522, -0.44], [1.07, -1.485]],
        headings=[3.71, 0.27],
        goals=[[-2.9, -3.89], [5.1, 1.48]],
    )
    assert (cfg.waypoints, cfg.obstacle_detection_radius) == ("roadmap", 0.3)  # the scenario's own defaults
    s = mj_saferl.run_episode(cfg).summary
    assert s["collision_free"] and s["violations"] == 0 and s["obstacle_contacts"] == 0
    assert s["reached"] == 2 and s["sim_seconds"] < 10.0
