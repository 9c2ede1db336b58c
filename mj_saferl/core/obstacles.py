"""Static obstacles: discs, boxes and wall segments, their signed distance, its gradient and a static grid.

An obstacle is a non-learning, non-moving neighbour (the paper's (10) generalised): robot i at p feels

    V_io(p) = ( min(0, (d^2 - R^2) / (d^2 - r_o^2)) )^2,   d = d_o(p) the signed distance from p to the
                                                          obstacle's surface (negative inside),

with r_o the obstacle's own safety distance (centre of the robot to the surface). Only obstacles with
d <= R are sensed. The term is robot i's alone (the obstacle does not move and does not learn), so it
enters V_ii whole: there is no partner to share it with.

Arrays (one row per obstacle), built once by :func:`pack` from the config:

- ``kind`` (M,) int: DISC, BOX or SEGMENT;
- ``geo`` (M, 6) float: DISC (cx, cy, radius), BOX (cx, cy, hx, hy, cos yaw, sin yaw),
  SEGMENT (ax, ay, bx, by, half thickness) — a segment wall is a capsule of that radius around ab;
- ``safe`` (M,) float: r_o, metres from the robot's centre to the surface.

The static grid (``cells``) lists, for each square cell of side h, the obstacles whose surface comes
within ``reach`` of the cell: a robot's candidates are the list of its cell, O(1) per robot however many
obstacles there are.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from .jit import njit

DISC, BOX, SEGMENT = 0, 1, 2
KINDS = {"disc": DISC, "box": BOX, "segment": SEGMENT}
DEFAULT_WALL_THICKNESS = 0.02  # m, a segment wall's full thickness unless given
TURN_FADE = 0.1  # obstacle_turn: full turn once the heading runs into the barrier by more than this (cosine)


class ObstacleError(ValueError):
    """A malformed obstacle description (one line: the field, the value, what was expected)."""


@dataclass(frozen=True)
class Obstacle:
    """One static obstacle. kind: "disc" | "box" | "segment"; safety_distance: r_o (None: the config's r)."""

    kind: str
    centre: tuple[float, float] = (0.0, 0.0)  # disc, box
    radius: float = 0.0  # disc
    half_sizes: tuple[float, float] = (0.0, 0.0)  # box
    yaw: float = 0.0  # box, radians
    a: tuple[float, float] = (0.0, 0.0)  # segment end points
    b: tuple[float, float] = (0.0, 0.0)
    thickness: float = DEFAULT_WALL_THICKNESS  # segment
    safety_distance: float | None = None

    def as_dict(self) -> dict[str, Any]:
        """The TOML table of this obstacle (only the keys its kind uses)."""
        keys = {
            "disc": ("centre", "radius"),
            "box": ("centre", "half_sizes", "yaw"),
            "segment": ("a", "b", "thickness"),
        }[self.kind]
        out: dict[str, Any] = {"kind": self.kind}
        for k in keys:
            v = getattr(self, k)
            out[k] = list(v) if isinstance(v, tuple) else v
        if self.safety_distance is not None:
            out["safety_distance"] = self.safety_distance
        return out


_KEYS = {"disc": {"centre", "radius"}, "box": {"centre", "half_sizes", "yaw"}, "segment": {"a", "b", "thickness"}}


def _num(where: str, key: str, v, positive: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float, np.number)) or not math.isfinite(float(v)):
        raise ObstacleError(f"{where}.{key}: got {v!r}, expected a finite number")
    if positive and not float(v) > 0:
        raise ObstacleError(f"{where}.{key}: got {v!r}, expected > 0")
    return float(v)


def _pt(where: str, key: str, v) -> tuple[float, float]:
    if not isinstance(v, (list, tuple)) or len(v) != 2:
        raise ObstacleError(f"{where}.{key}: got {v!r}, expected [x, y]")
    return (_num(where, key, v[0]), _num(where, key, v[1]))


def parse(value, where: str = "obstacles") -> tuple[Obstacle, ...]:
    """Obstacles from config values: a list of tables with ``kind`` and that kind's keys (or Obstacle)."""
    if value is None:
        return ()
    if not isinstance(value, (list, tuple)):
        raise ObstacleError(f"{where}: got {value!r}, expected a list of tables")
    out = []
    for k, o in enumerate(value):
        w = f"{where}[{k}]"
        if isinstance(o, Obstacle):
            o = o.as_dict()
        if not isinstance(o, dict):
            raise ObstacleError(f"{w}: got {o!r}, expected a table with kind = \"disc\" | \"box\" | \"segment\"")
        kind = o.get("kind")
        if kind not in _KEYS:
            raise ObstacleError(f"{w}.kind: got {kind!r}, expected one of {sorted(_KEYS)}")
        extra = set(o) - _KEYS[kind] - {"kind", "safety_distance"}
        if extra:
            raise ObstacleError(
                f"{w}: unknown key {sorted(extra)[0]!r} for a {kind}, expected "
                f"{sorted(_KEYS[kind] | {'safety_distance'})}"
            )
        required = _KEYS[kind] - {"yaw", "thickness"}
        missing = required - set(o)
        if missing:
            raise ObstacleError(f"{w}: missing {sorted(missing)[0]!r} for a {kind}")
        sd = o.get("safety_distance")
        sd = None if sd is None else _num(w, "safety_distance", sd, positive=True)
        if kind == "disc":
            ob = Obstacle(
                "disc",
                centre=_pt(w, "centre", o["centre"]),
                radius=_num(w, "radius", o["radius"], True),
                safety_distance=sd,
            )
        elif kind == "box":
            hs = _pt(w, "half_sizes", o["half_sizes"])
            if not (hs[0] > 0 and hs[1] > 0):
                raise ObstacleError(f"{w}.half_sizes: got {list(hs)}, expected both > 0")
            ob = Obstacle(
                "box",
                centre=_pt(w, "centre", o["centre"]),
                half_sizes=hs,
                yaw=_num(w, "yaw", o.get("yaw", 0.0)),
                safety_distance=sd,
            )
        else:
            a, b = _pt(w, "a", o["a"]), _pt(w, "b", o["b"])
            if a == b:
                raise ObstacleError(f"{w}: a = b = {list(a)}, expected a segment of positive length")
            th = _num(w, "thickness", o.get("thickness", DEFAULT_WALL_THICKNESS), True)
            ob = Obstacle("segment", a=a, b=b, thickness=th, safety_distance=sd)
        out.append(ob)
    return tuple(out)


def arena_walls(half_x: float, half_y: float, thickness: float = DEFAULT_WALL_THICKNESS) -> tuple[Obstacle, ...]:
    """The four walls of the rectangle [-half_x, half_x] x [-half_y, half_y] (their inner faces on it)."""
    t = thickness / 2
    X, Y = half_x + t, half_y + t
    corners = [(-X, -Y), (X, -Y), (X, Y), (-X, Y)]
    return tuple(Obstacle("segment", a=corners[k], b=corners[(k + 1) % 4], thickness=thickness) for k in range(4))


class Packed(NamedTuple):
    """What the kernel reads (see the module docstring)."""

    kind: np.ndarray  # (M,) int64
    geo: np.ndarray  # (M, 6)
    safe: np.ndarray  # (M,) r_o
    origin: np.ndarray  # (2,) lower-left corner of the grid
    h: float  # cell side, m
    gx: int  # cells along x
    gy: int  # cells along y
    start: np.ndarray  # (gx*gy + 1,) CSR offsets into items
    items: np.ndarray  # obstacle indices, cell by cell
    reach: float  # every obstacle within this distance of a cell is in its list
    sense: float  # R_o <= reach: the range of an obstacle's term of (10) in the critic


def pack(obstacles: tuple[Obstacle, ...], default_safety: float, reach: float, sense: float | None = None) -> Packed:
    """Arrays and the static grid for the kernel. reach: the sensing radius the lists must cover (>= R);
    sense: the range R_o of the critic's obstacle term of (10) (default: reach), at most reach."""
    checked = sense is not None  # then every r_o must be below it (else the term of (10) is not a barrier)
    sense = float(reach) if sense is None else float(sense)
    if not 0 < sense <= reach:
        raise ValueError(f"sense: got {sense!r}, expected 0 < sense <= reach = {reach!r}")
    M = len(obstacles)
    kind = np.zeros(M, np.int64)
    geo = np.zeros((M, 6))
    safe = np.zeros(M)
    for k, o in enumerate(obstacles):
        kind[k] = KINDS[o.kind]
        safe[k] = default_safety if o.safety_distance is None else o.safety_distance
        if o.kind == "disc":
            geo[k, :3] = (*o.centre, o.radius)
        elif o.kind == "box":
            geo[k] = (*o.centre, *o.half_sizes, math.cos(o.yaw), math.sin(o.yaw))
        else:
            geo[k, :5] = (*o.a, *o.b, o.thickness / 2)
    if M == 0:
        return Packed(
            kind, geo, safe, np.zeros(2), 1.0, 1, 1, np.zeros(2, np.int64), np.zeros(0, np.int64), reach, sense
        )
    lo, hi = np.full(2, np.inf), np.full(2, -np.inf)
    for k in range(M):
        blo, bhi = _bounds(kind[k], geo[k])
        lo, hi = np.minimum(lo, blo), np.maximum(hi, bhi)
    lo, hi = lo - reach, hi + reach
    h = max(reach, 1e-3)
    gx, gy = int((hi[0] - lo[0]) / h) + 1, int((hi[1] - lo[1]) / h) + 1
    while gx * gy > 4 * M + 4096:  # bounded memory for sparse, wide scenes
        h *= 1.5
        gx, gy = int((hi[0] - lo[0]) / h) + 1, int((hi[1] - lo[1]) / h) + 1
    if checked and np.any(safe >= sense):
        k = int(np.argmax(safe >= sense))
        raise ObstacleError(
            f"obstacles[{k}].safety_distance: got {safe[k]:g}, expected < the obstacle detection radius R_o = {sense:g}"
        )
    start, items = _grid(kind, geo, lo, h, gx, gy, reach)
    return Packed(kind, geo, safe, lo, h, gx, gy, start, items, reach, sense)


def _bounds(kind: int, g: np.ndarray):
    if kind == DISC:
        return g[:2] - g[2], g[:2] + g[2]
    if kind == BOX:
        ex = abs(g[4]) * g[2] + abs(g[5]) * g[3]
        ey = abs(g[5]) * g[2] + abs(g[4]) * g[3]
        return g[:2] - (ex, ey), g[:2] + (ex, ey)
    a, b = g[:2], g[2:4]
    return np.minimum(a, b) - g[4], np.maximum(a, b) + g[4]


@njit
def _in_cell(kind, g, lo, h, cx, cy, reach):
    """Whether the obstacle's surface may come within reach of cell (cx, cy): distance to the cell centre
    <= reach + half the cell diagonal."""
    px, py = lo[0] + (cx + 0.5) * h, lo[1] + (cy + 0.5) * h
    d, _, _ = surface_distance(kind, g, px, py)
    return d <= reach + h * np.sqrt(0.5)


@njit
def _grid(kind, geo, lo, h, gx, gy, reach):
    """CSR lists of the static grid: (start (gx*gy + 1,), items)."""
    start = np.zeros(gx * gy + 1, np.int64)
    for cx in range(gx):
        for cy in range(gy):
            for k in range(len(kind)):
                if _in_cell(kind[k], geo[k], lo, h, cx, cy, reach):
                    start[cx * gy + cy + 1] += 1
    for c in range(gx * gy):
        start[c + 1] += start[c]
    items = np.empty(start[gx * gy], np.int64)
    fill = start[:-1].copy()
    for cx in range(gx):
        for cy in range(gy):
            c = cx * gy + cy
            for k in range(len(kind)):
                if _in_cell(kind[k], geo[k], lo, h, cx, cy, reach):
                    items[fill[c]] = k
                    fill[c] += 1
    return start, items


# -- geometry (compiled; one obstacle, one point or one segment) ------------------------------


@njit(inline="always")
def _point_segment(px, py, ax, ay, bx, by):
    """Closest point of segment ab to p: (qx, qy)."""
    dx, dy = bx - ax, by - ay
    L2 = dx * dx + dy * dy
    t = 0.0
    if L2 > 0.0:
        t = min(1.0, max(0.0, ((px - ax) * dx + (py - ay) * dy) / L2))
    return ax + t * dx, ay + t * dy


@njit(inline="always")
def _sd(kind, g0, g1, g2, g3, g4, g5, px, py):
    """surface_distance on the obstacle's six geometry numbers (scalars: no array views in the hot loops)."""
    if kind == DISC:
        vx, vy = px - g0, py - g1
        L = np.sqrt(vx * vx + vy * vy)
        if L == 0.0:
            return -g2, 1.0, 0.0
        return L - g2, vx / L, vy / L
    if kind == SEGMENT:
        qx, qy = _point_segment(px, py, g0, g1, g2, g3)
        vx, vy = px - qx, py - qy
        L = np.sqrt(vx * vx + vy * vy)
        if L == 0.0:  # on the centre line: any normal of the segment
            dx, dy = g2 - g0, g3 - g1
            n = np.sqrt(dx * dx + dy * dy)
            return -g4, -dy / n, dx / n
        return L - g4, vx / L, vy / L
    # BOX: in the box frame
    c, s = g4, g5
    rx, ry = px - g0, py - g1
    lx, ly = c * rx + s * ry, -s * rx + c * ry
    sx = 1.0 if lx >= 0.0 else -1.0
    sy = 1.0 if ly >= 0.0 else -1.0
    qx, qy = abs(lx) - g2, abs(ly) - g3
    if qx > 0.0 or qy > 0.0:
        ox, oy = max(qx, 0.0), max(qy, 0.0)
        d = np.sqrt(ox * ox + oy * oy)
        gxl, gyl = sx * ox / d, sy * oy / d
    elif qx > qy:
        d, gxl, gyl = qx, sx, 0.0
    else:
        d, gxl, gyl = qy, 0.0, sy
    return d, c * gxl - s * gyl, s * gxl + c * gyl


@njit(inline="always")
def _sd_at(kind, geo, k, px, py):
    return _sd(kind[k], geo[k, 0], geo[k, 1], geo[k, 2], geo[k, 3], geo[k, 4], geo[k, 5], px, py)


@njit
def surface_distance(kind, g, px, py):
    """Signed distance d_o(p) from p to the obstacle's surface (negative inside) and its gradient
    (the outward unit normal at the closest surface point): (d, nx, ny). g: the obstacle's row of geo."""
    return _sd(kind, g[0], g[1], g[2], g[3], g[4], g[5], px, py)


@njit(inline="always")
def _pseg2(px, py, ax, ay, bx, by):
    """Squared distance from p to segment ab."""
    qx, qy = _point_segment(px, py, ax, ay, bx, by)
    return (px - qx) * (px - qx) + (py - qy) * (py - qy)


@njit(inline="always")
def _seg_seg(p0x, p0y, p1x, p1y, ax, ay, bx, by):
    """Distance between segments p0p1 and ab (0 if they cross)."""
    d1x, d1y, d2x, d2y = p1x - p0x, p1y - p0y, bx - ax, by - ay
    den = d1x * d2y - d1y * d2x
    if den != 0.0:
        t = ((ax - p0x) * d2y - (ay - p0y) * d2x) / den
        u = ((ax - p0x) * d1y - (ay - p0y) * d1x) / den
        if 0.0 <= t <= 1.0 and 0.0 <= u <= 1.0:
            return 0.0
    best = min(
        _pseg2(p0x, p0y, ax, ay, bx, by),
        _pseg2(p1x, p1y, ax, ay, bx, by),
        _pseg2(ax, ay, p0x, p0y, p1x, p1y),
        _pseg2(bx, by, p0x, p0y, p1x, p1y),
    )
    return np.sqrt(best)


@njit(inline="always")
def _sw(kind, g0, g1, g2, g3, g4, g5, p0x, p0y, p1x, p1y):
    """swept_distance on the six geometry numbers."""
    if kind == DISC:
        return np.sqrt(_pseg2(g0, g1, p0x, p0y, p1x, p1y)) - g2
    if kind == SEGMENT:
        return _seg_seg(p0x, p0y, p1x, p1y, g0, g1, g2, g3) - g4
    # BOX, in the box frame: if the step meets the rectangle (Liang-Barsky clip) the distance is <= 0;
    # else the closest approach of two disjoint convex sets is at a vertex of one of them: the step's
    # end points against the box, the box's corners against the step
    c, s = g4, g5
    hx, hy = g2, g3
    rx, ry = p0x - g0, p0y - g1
    l0x, l0y = c * rx + s * ry, -s * rx + c * ry
    rx, ry = p1x - g0, p1y - g1
    l1x, l1y = c * rx + s * ry, -s * rx + c * ry
    dx, dy = l1x - l0x, l1y - l0y
    t0, t1 = 0.0, 1.0
    meets = True
    for k in range(4):
        if k == 0:
            pk, qk = -dx, l0x + hx
        elif k == 1:
            pk, qk = dx, hx - l0x
        elif k == 2:
            pk, qk = -dy, l0y + hy
        else:
            pk, qk = dy, hy - l0y
        if pk == 0.0:
            if qk < 0.0:
                meets = False
        else:
            r = qk / pk
            if pk < 0.0:
                t0 = max(t0, r)
            else:
                t1 = min(t1, r)
    d0 = _sd(kind, g0, g1, g2, g3, g4, g5, p0x, p0y)[0]
    d1 = _sd(kind, g0, g1, g2, g3, g4, g5, p1x, p1y)[0]
    if meets and t0 <= t1:
        return min(d0, d1, 0.0)
    best = min(
        _pseg2(-hx, -hy, l0x, l0y, l1x, l1y),
        _pseg2(hx, -hy, l0x, l0y, l1x, l1y),
        _pseg2(hx, hy, l0x, l0y, l1x, l1y),
        _pseg2(-hx, hy, l0x, l0y, l1x, l1y),
    )
    return min(d0, d1, np.sqrt(best))


@njit
def swept_distance(kind, g, p0x, p0y, p1x, p1y):
    """The smallest signed surface distance along the straight step p0 -> p1 (exact when the step stays
    outside; <= 0 when it enters the obstacle). g: the obstacle's row of geo."""
    return _sw(kind, g[0], g[1], g[2], g[3], g[4], g[5], p0x, p0y, p1x, p1y)


@njit(inline="always")
def cell_range(px, py, origin, h, gx, gy, start):
    """(first, last) offsets into items of the cell holding p; an empty range outside the grid."""
    cx, cy = int(np.floor((px - origin[0]) / h)), int(np.floor((py - origin[1]) / h))
    if cx < 0 or cy < 0 or cx >= gx or cy >= gy:
        return 0, 0
    c = cx * gy + cy
    return start[c], start[c + 1]


@njit
def obstacle_potential(p, active, R, kind, geo, safe, origin, h, gx, gy, start, items, V, gV, bad):
    """Add every sensed obstacle's term of (10) (generalised: d the signed surface distance, r_o its own
    safety distance) to V_ii and dV_ii/dp_i of each active robot; obstacles with d_o > R are not sensed.

    Returns the index of a robot with some d_o <= r_o (where the term is undefined), with the obstacle in
    bad[0] and the distance in bad[1]; else -1."""
    R2 = R * R
    for i in range(p.shape[0]):
        if not active[i]:
            continue
        a, b = cell_range(p[i, 0], p[i, 1], origin, h, gx, gy, start)
        for t in range(a, b):
            k = items[t]
            d, nx, ny = _sd_at(kind, geo, k, p[i, 0], p[i, 1])
            if d > R:
                continue
            ro = safe[k]
            if d <= ro:
                bad[0], bad[1] = k, d
                return i
            v, coef = _term(d, ro, R2)
            V[i] += v
            gV[i, 0] += coef * nx
            gV[i, 1] += coef * ny
    return -1


@njit(inline="always")
def _term(d, ro, R2):
    """One obstacle's (10) at surface distance d (r_o < d <= R): (V_io, dV_io/dd); dV_io/dp = dV_io/dd n."""
    d2, ro2 = d * d, ro * ro
    S = min(0.0, (d2 - R2) / (d2 - ro2))  # (10) with d = d_o, r = r_o
    # dV/dp = 2 S dS/dd grad d,  dS/dd = 2 d (R^2 - r_o^2) / (d^2 - r_o^2)^2
    return S * S, 4.0 * S * d * (R2 - ro2) / ((d2 - ro2) * (d2 - ro2))


@njit
def obstacle_turn(p, th, goals, active, R, kind, geo, safe, origin, h, gx, gy, start, items, k, lam_w, eps, u):
    """The unicycle's turn-rate roundabout extended to obstacles: turn a heading that runs into the obstacles'
    barrier toward the barrier's tangent on the side of the robot's goal. u (N, 2) = (forward speed, turn rate)
    of (21), updated in place; goals (N, 2): what the critic tracks (the roadmap's waypoints, if any).

    With G_o the sum of the sensed obstacles' dV_io/dp (pointing into them), h = (cos th, sin th) and a = h . G_o
    (what forward motion costs): when a > 0 the turn rate gains

        omega_o = sigma k fade lam_w tanh(|G_o| / lam_w)   (sigma k |G_o| if lam_w = inf),
        fade = min(1, a / (eps |G_o|)),

    added to omega and clipped to lam_w. sigma = +1 (left) when the goal direction g - p lies left of G_o
    ((g - p) . J G_o > 0), -1 when right; if it lies straight along G_o, the side the heading leans to
    (-sign(J h . G_o)), else right (the roundabout's common sense). Measured reasons: a unicycle sliding along a
    wall with its goal ahead, tilted into the wall by a little, stalled where the tilt times the barrier's
    gradient cancelled the goal's pull (corridor seed 0: 0.15 m from a wall, |G_o| ~ 2400, v -> 0 for 50 s);
    turning to the side it leans to instead of the goal's made a new standoff at a block's corner, the turn
    balancing the critic's own turn toward its waypoint on the other side (blocks seed 0: u = 0 for 40 s).
    omega does not enter dV/dt = v h . dV_ii/dp: the barrier's argument is untouched at the instant it acts,
    and the forward speed is left to (21) and the guard."""
    R2 = R * R
    for i in range(p.shape[0]):
        if not active[i]:
            continue
        gox, goy = 0.0, 0.0
        a_, b_ = cell_range(p[i, 0], p[i, 1], origin, h, gx, gy, start)
        for t in range(a_, b_):
            m = items[t]
            d, nx, ny = _sd_at(kind, geo, m, p[i, 0], p[i, 1])
            if d > R or d <= safe[m]:
                continue
            coef = _term(d, safe[m], R2)[1]
            gox += coef * nx
            goy += coef * ny
        C, S = np.cos(th[i]), np.sin(th[i])
        a = C * gox + S * goy
        if a <= 0.0:
            continue  # moving forward does not run into the obstacles' barrier
        side = (goals[i, 1] - p[i, 1]) * gox - (goals[i, 0] - p[i, 0]) * goy  # (g - p) . J G_o
        if side == 0.0:
            side = S * gox - C * goy  # -(J h . G_o): the side the heading leans to
        sigma = 1.0 if side > 0.0 else -1.0
        ng = np.sqrt(gox * gox + goy * goy)
        fade = min(1.0, a / (eps * ng))
        w = u[i, 1] + sigma * k * fade * (ng if lam_w == np.inf else lam_w * np.tanh(ng / lam_w))
        if lam_w != np.inf:
            w = min(lam_w, max(-lam_w, w))
        u[i, 1] = w


@njit
def audit_obstacles(p0, p1, active, kind, geo, safe, origin, h, gx, gy, start, items, reach, ost, ofs, t):
    """Audit the step p0 -> p1 of every active robot against the obstacles: centre-to-surface distance at
    p1 and the swept distance of the straight step, against each obstacle's r_o.

    ost (int counters): [violations, violating steps, first robot, first obstacle, first kind (0 centre,
    1 swept)]; ofs (float): [min distance, min swept distance, first time, first distance].
    Candidates: the cell list of p1 (every obstacle within ``reach`` of p1); a robot that moved more than
    reach - max r_o in this step is checked against every obstacle. Returns the violation count."""
    M = len(kind)
    if M == 0:
        return 0
    ro_max = 0.0
    for k in range(M):
        ro_max = max(ro_max, safe[k])
    nbad = 0
    worst_i, worst_k, worst_d, worst_kind = -1, -1, np.inf, 0
    for i in range(p1.shape[0]):
        if not active[i]:
            continue
        step = np.hypot(p1[i, 0] - p0[i, 0], p1[i, 1] - p0[i, 1])
        a, b = cell_range(p1[i, 0], p1[i, 1], origin, h, gx, gy, start)
        full = step > reach - ro_max
        n = M if full else b - a
        for t_ in range(n):
            k = t_ if full else items[a + t_]
            dc, _, _ = _sd_at(kind, geo, k, p1[i, 0], p1[i, 1])
            ofs[0] = min(ofs[0], dc)
            if dc - step > safe[k] and dc - step >= ofs[1]:
                continue  # the distance is 1-Lipschitz: the step stays above dc - step, no news
            ds = min(
                dc,
                _sw(
                    kind[k],
                    geo[k, 0],
                    geo[k, 1],
                    geo[k, 2],
                    geo[k, 3],
                    geo[k, 4],
                    geo[k, 5],
                    p0[i, 0],
                    p0[i, 1],
                    p1[i, 0],
                    p1[i, 1],
                ),
            )
            ofs[1] = min(ofs[1], ds)
            if ds <= safe[k]:
                nbad += 1
                if ds < worst_d:
                    worst_i, worst_k, worst_d = i, k, ds
                    worst_kind = 0 if dc <= safe[k] else 1
    if nbad:
        ost[0] += nbad
        ost[1] += 1
        if ost[2] < 0:
            ost[2], ost[3], ost[4] = worst_i, worst_k, worst_kind
            ofs[2], ofs[3] = t, worst_d
    return nbad


def counters():
    """Fresh (ost, ofs) for audit_obstacles: no violation yet, minima at inf."""
    ost = np.zeros(5, np.int64)
    ost[2] = ost[3] = -1
    ofs = np.array([np.inf, np.inf, np.nan, np.nan])
    return ost, ofs


def distance(o: Obstacle, points: np.ndarray, default_safety: float = 0.0) -> np.ndarray:
    """Signed surface distance (M,) of points (M, 2) to one obstacle (NumPy-facing, for checks and tests)."""
    P = pack((o,), default_safety, 1.0)
    pts = np.atleast_2d(np.asarray(points, dtype=float))
    return np.array([surface_distance(P.kind[0], P.geo[0], x, y)[0] for x, y in pts])


@njit
def sensed(p, active, R, kind, geo, safe, origin, h, gx, gy, start, items):
    """Every (robot, obstacle) pair with the obstacle's surface within R of the active robot, as arrays:
    (robot (P,), obstacle (P,), signed distance d (P,), outward normal (P, 2)) — what the guard and the
    baselines see of the obstacles (the same sensing rule as the critic's)."""
    N = p.shape[0]
    cap = 0
    for i in range(N):
        if active[i]:
            a, b = cell_range(p[i, 0], p[i, 1], origin, h, gx, gy, start)
            cap += b - a
    rob, obs = np.empty(cap, np.int64), np.empty(cap, np.int64)
    dist, nrm = np.empty(cap), np.empty((cap, 2))
    m = 0
    for i in range(N):
        if not active[i]:
            continue
        a, b = cell_range(p[i, 0], p[i, 1], origin, h, gx, gy, start)
        for t in range(a, b):
            k = items[t]
            d, nx, ny = _sd_at(kind, geo, k, p[i, 0], p[i, 1])
            if d <= R:
                rob[m], obs[m], dist[m], nrm[m, 0], nrm[m, 1] = i, k, d, nx, ny
                m += 1
    return rob[:m], obs[:m], dist[:m], nrm[:m]


def polygon(o: Obstacle, inflate: float = 0.0, sides: int = 16) -> list[tuple[float, float]]:
    """Counter-clockwise vertices of a convex polygon that contains the obstacle grown by ``inflate`` m
    (RVO2's obstacle form): a disc's circumscribed polygon, a box's grown rectangle, a wall's grown
    rectangle along the segment (which contains the capsule)."""
    if o.kind == "disc":
        rad = (o.radius + inflate) / math.cos(math.pi / sides)
        ang = [2 * math.pi * k / sides for k in range(sides)]
        return [(o.centre[0] + rad * math.cos(a), o.centre[1] + rad * math.sin(a)) for a in ang]
    if o.kind == "box":
        c, s = math.cos(o.yaw), math.sin(o.yaw)
        hx, hy = o.half_sizes[0] + inflate, o.half_sizes[1] + inflate
        return [
            (o.centre[0] + c * x - s * y, o.centre[1] + s * x + c * y)
            for x, y in ((-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy))
        ]
    (ax, ay), (bx, by) = o.a, o.b
    L = math.hypot(bx - ax, by - ay)
    ux, uy = (bx - ax) / L, (by - ay) / L
    w = o.thickness / 2 + inflate
    return [
        (ax - w * ux + w * uy, ay - w * uy - w * ux),
        (bx + w * ux + w * uy, by + w * uy - w * ux),
        (bx + w * ux - w * uy, by + w * uy + w * ux),
        (ax - w * ux - w * uy, ay - w * uy + w * ux),
    ]
