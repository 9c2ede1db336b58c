"""Waypoints among static obstacles: a visibility-graph roadmap computed once per episode.

A purely reactive controller that aims straight at its goal -- the critic's (21) with the error z~ = z - z_g,
ORCA's preferred velocity, the CBF's nominal control -- stops in front of a wall whose far side holds its goal:
there the goal's pull and the wall's push cancel (a local minimum of the potential; Assumption 2.4 has no
obstacle counterpart). RVO2's own examples give their agents a roadmap for exactly this. So does this module:

- **Nodes**: the vertices of every obstacle's containing polygon (:func:`mj_saferl.core.obstacles.polygon`)
  grown by max(r_o + ``NODE_FACTOR`` x clearance, ``node_distance``), kept when they lie farther than
  r_o + clearance from every obstacle surface; where such a vertex is not free, the vertex grown by
  r_o + ``NODE_FACTOR`` x clearance instead. The episode passes the range R_o of the critic's obstacle term of
  (10) as ``node_distance``: a node inside that band is a point the critic's pull cannot reach against the
  barrier (measured: unicycles stalled 0.5 m short of nodes 0.25 m from a face with R_o = R = 1 m).
- **Edges**: two points *see* each other when the straight segment between them stays farther than
  r_o + clearance from every obstacle surface (the exact swept distance of the audit); an edge's cost is
  its length. Dijkstra from every robot's goal gives D[i, j], the cheapest collision-free path from node j to
  goal i (built once, O(V^2 M) visibility tests).
- **Passing side** (``KEEP_RIGHT``): a path's cost is its length plus KEEP_RIGHT x the signed area it encloses
  with the straight line from the goal back to where it starts, positive when it runs left of that line (the
  leg a -> b adds -KEEP_RIGHT cross(a - g, b - g) / 2, so the costs stay additive and Dijkstra applies, per
  robot on directed edges). Among near-equal ways round an obstacle a robot takes the one on its right, and
  two robots going opposite ways take opposite ones: in ``blocks`` the four groups' shortest paths through
  the centre are two exact ties (mirror images about each group's diagonal), which left head-on pairs
  stalled at an inner corner of a block; with the area term each group takes the way on its right.
- **Waypoint** (every control step, every active robot at p): its final goal if it sees it, else the node j
  it sees minimising the cost of the leg p -> n_j plus D[i, j] -- the first vertex of the cheapest roadmap path
  from p (a robot sees along segments that keep ``ROBOT_FACTOR`` x clearance beyond r_o, so that it turns to the next
  node before it reaches a corner's; it skips a node it stands on). The
  controller then tracks this waypoint as its z_g (the paper's z~ is the error to the current waypoint);
  arrival, removal and the episode's success still count the final goal only. A robot pushed into the
  clearance band by its neighbours sees along segments that do not come closer to an obstacle than it
  already is (less ``BAND_SLACK``); a robot that sees nothing keeps its previous waypoint.

The roadmap steers; it does not keep anyone safe (the critic's barrier, the guard, ORCA's and the CBF's
obstacle constraints do that, unchanged).
"""

from __future__ import annotations

import math

import numpy as np

from .jit import njit
from .obstacles import Obstacle, _sd, _sw, pack, polygon

WAYPOINT_MODES = ("none", "roadmap")  # Config.waypoints: track the goal, or the roadmap's waypoint
DEFAULT_CLEARANCE = 0.1  # m beyond r_o: the roadmap's segments keep this far from every obstacle surface
NODE_FACTOR = 1.5  # nodes sit at least NODE_FACTOR x clearance beyond r_o (the edges along a face see)
ROBOT_FACTOR = 0.5  # a robot's segments keep ROBOT_FACTOR x clearance beyond r_o
BAND_SLACK = 0.02  # m: a robot inside the clearance band sees along segments this much closer
DISC_SIDES = 8  # a disc's nodes: the vertices of its circumscribed octagon
# the passing side: a path's cost is its length plus KEEP_RIGHT (1/m) x the signed area (m^2) it encloses with the
# straight line back from the goal, positive when it runs left of that line (each leg a -> b adds KEEP_RIGHT x
# cross(a - g, b - g) / 2 with the sign turned, at least EDGE_FLOOR x its length)
KEEP_RIGHT = 0.02
EDGE_FLOOR = 0.25


@njit(error_model="python")
def _sees(kind, geo, lo, hi, thr, rel, px, py, qx, qy):
    """Whether segment p -> q stays farther than its threshold from every obstacle: thr[k], or when rel
    (p is a robot) min(thr[k], d_k(p) - BAND_SLACK). lo / hi: each obstacle's bounding box grown by thr."""
    bx0, bx1, by0, by1 = min(px, qx), max(px, qx), min(py, qy), max(py, qy)
    for k in range(len(kind)):
        if bx1 < lo[k, 0] or bx0 > hi[k, 0] or by1 < lo[k, 1] or by0 > hi[k, 1]:
            continue  # the segment's box misses the obstacle's grown box: farther than thr[k]
        g = geo[k]
        t = thr[k]
        if rel:
            d0 = _sd(kind[k], g[0], g[1], g[2], g[3], g[4], g[5], px, py)[0]
            t = min(t, d0 - BAND_SLACK)
        if _sw(kind[k], g[0], g[1], g[2], g[3], g[4], g[5], px, py, qx, qy) <= t:
            return False
    return True


@njit(error_model="python")
def _edges(kind, geo, lo, hi, thr, pts):
    """(V, V) edge lengths between the points that see each other (0 elsewhere: no edge)."""
    V = len(pts)
    W = np.zeros((V, V))
    for a in range(V):
        for b in range(a + 1, V):
            if _sees(kind, geo, lo, hi, thr, False, pts[a, 0], pts[a, 1], pts[b, 0], pts[b, 1]):
                W[a, b] = W[b, a] = math.hypot(pts[a, 0] - pts[b, 0], pts[a, 1] - pts[b, 1])
    return W


@njit(error_model="python")
def _leg(px, py, qx, qy, gx, gy, length, keep):
    """The cost of the leg p -> q of a path to the goal g: its length plus the passing side's area term."""
    left = -((px - gx) * (qy - gy) - (py - gy) * (qx - gx)) / 2  # > 0: p -> q runs left of the line g -> p
    return max(length + keep * left, EDGE_FLOOR * length)


@njit(error_model="python")
def _waypoints(kind, geo, lo, hi, thr, nodes, D, goals, p, active, keep, out):
    """out[i]: the waypoint of each active robot (see the module docstring); inactive rows untouched.
    keep: KEEP_RIGHT (0: the shortest path)."""
    N, V = len(p), len(nodes)
    for i in range(N):
        if not active[i]:
            continue
        px, py = p[i, 0], p[i, 1]
        if _sees(kind, geo, lo, hi, thr, True, px, py, goals[i, 0], goals[i, 1]):
            out[i, 0], out[i, 1] = goals[i, 0], goals[i, 1]
            continue
        cost = np.empty(V)
        for j in range(V):
            dj = math.hypot(nodes[j, 0] - px, nodes[j, 1] - py)
            cj = dj if keep == 0.0 else _leg(px, py, nodes[j, 0], nodes[j, 1], goals[i, 0], goals[i, 1], dj, keep)
            cost[j] = cj + D[i, j] if dj >= 1e-6 else np.inf  # skip a node the robot stands on
        for j in np.argsort(cost):  # the cheapest node it sees: test in order of cost, stop at the first
            if not np.isfinite(cost[j]):
                break
            if _sees(kind, geo, lo, hi, thr, True, px, py, nodes[j, 0], nodes[j, 1]):
                out[i, 0], out[i, 1] = nodes[j, 0], nodes[j, 1]
                break


@njit(error_model="python")
def _directed(W, pts, g, keep):
    """(K, K) directed leg costs (_leg) of the edges of W (lengths, 0: none) among pts (K, 2), for goal g."""
    K = len(pts)
    out = np.zeros((K, K))
    for a in range(K):
        for b in range(K):
            if W[a, b] > 0.0:
                out[a, b] = _leg(pts[a, 0], pts[a, 1], pts[b, 0], pts[b, 1], g[0], g[1], W[a, b], keep)
    return out


class Roadmap:
    """The visibility-graph roadmap of one episode (see the module docstring).

    obstacles: the episode's; safe: (M,) their r_o; goals: (N, 2) final goals, metres;
    clearance: m beyond r_o that the roadmap's segments keep; node_distance: m from the surface of the nodes
    where there is room."""

    def __init__(
        self,
        obstacles: tuple[Obstacle, ...],
        safe: np.ndarray,
        goals: np.ndarray,
        clearance: float = DEFAULT_CLEARANCE,
        node_distance: float = 0.0,
        keep_right: float = KEEP_RIGHT,
    ):
        from scipy.sparse import csr_matrix
        from scipy.sparse.csgraph import dijkstra

        if clearance <= 0:
            raise ValueError(f"waypoint_clearance: got {clearance!r}, expected > 0 m")
        self.obstacles = tuple(obstacles)
        P = pack(self.obstacles, 0.0, 1.0)
        self.kind, self.geo = P.kind, P.geo
        self.safe = np.asarray(safe, dtype=float).reshape(len(self.kind))
        self.thr = self.safe + clearance
        self.thr_robot = self.safe + ROBOT_FACTOR * clearance
        self.clearance, self.node_distance = float(clearance), float(node_distance)
        if not (math.isfinite(keep_right) and keep_right >= 0):
            raise ValueError(f"keep_right: got {keep_right!r}, expected a finite number >= 0 (1/m)")
        self.keep_right = float(keep_right)
        self.goals = np.array(goals, dtype=float, order="C")  # a copy: the final goals, never steered
        M, N = len(self.kind), len(self.goals)
        self.lo, self.hi = np.zeros((M, 2)), np.zeros((M, 2))
        for k, o in enumerate(self.obstacles):
            v = np.asarray(polygon(o))
            self.lo[k], self.hi[k] = v.min(0) - self.thr[k], v.max(0) + self.thr[k]

        def free(x, y):
            return all(_sd(self.kind[k], *self.geo[k], x, y)[0] > self.thr[k] for k in range(M))

        nodes = []
        for o, s in zip(self.obstacles, self.safe):
            near = float(s) + NODE_FACTOR * clearance
            far = max(near, self.node_distance)
            for xy_far, xy_near in zip(
                polygon(o, inflate=far, sides=DISC_SIDES), polygon(o, inflate=near, sides=DISC_SIDES)
            ):
                xy = xy_far if free(*xy_far) else xy_near if free(*xy_near) else None
                if xy is not None:
                    nodes.append(xy)
        self.nodes = np.ascontiguousarray(np.asarray(nodes, dtype=float).reshape(-1, 2))
        V = len(self.nodes)
        pts = np.ascontiguousarray(np.vstack([self.nodes, self.goals]))
        W = _edges(self.kind, self.geo, self.lo, self.hi, self.thr, pts)
        W[V:, V:] = 0.0  # goals are ends, not corners: no goal-to-goal shortcuts
        if self.keep_right == 0.0:
            dist = dijkstra(csr_matrix(W), directed=False, indices=np.arange(V, V + N))  # (N, V + N)
            self.D = np.ascontiguousarray(dist[:, :V])
        else:  # each robot's own directed costs (the area term depends on its goal), Dijkstra from its goal
            self.D = np.empty((N, V))
            for i in range(N):
                idx = np.r_[np.arange(V), V + i]
                Wi = _directed(W[np.ix_(idx, idx)], pts[idx], self.goals[i], self.keep_right)
                self.D[i] = dijkstra(csr_matrix(Wi.T), directed=True, indices=V)[:V]  # (transposed: to the goal)
        self.edges = int(np.count_nonzero(W[:V, :V])) // 2

    def waypoints(self, p: np.ndarray, active: np.ndarray, out: np.ndarray) -> np.ndarray:
        """Update out (N, 2) in place: each active robot's waypoint from its position p (N, 2)."""
        _waypoints(
            self.kind,
            self.geo,
            self.lo,
            self.hi,
            self.thr_robot,
            self.nodes,
            self.D,
            self.goals,
            np.ascontiguousarray(p, dtype=float),
            np.asarray(active, dtype=bool),
            self.keep_right,
            out,
        )
        return out

    def connects(self, starts: np.ndarray) -> np.ndarray:
        """(N,) bool: whether robot i at starts[i] sees its goal or a node from which the roadmap reaches it."""
        starts = np.asarray(starts, dtype=float)
        out = np.full_like(starts, np.nan)
        self.waypoints(starts, np.ones(len(starts), dtype=bool), out)
        return np.isfinite(out).all(axis=1)

    def path(self, start, i: int, max_len: int = 1000) -> np.ndarray:
        """The roadmap path (K, 2) robot i would follow from ``start`` if it moved exactly to each waypoint in
        turn: start, the nodes, its goal. Raises ValueError if the goal is not reached from start."""
        p = np.array([start], dtype=float)
        out = p.copy()
        pts = [p[0].copy()]
        N = len(self.goals)
        act = np.zeros(N, dtype=bool)
        act[i] = True
        P = np.repeat(p, N, 0)
        O = np.repeat(out, N, 0)
        for _ in range(max_len):
            O[i] = np.nan
            self.waypoints(P, act, O)
            if not np.isfinite(O[i]).all():
                raise ValueError(f"roadmap: robot {i} sees no waypoint from {tuple(P[i])}")
            pts.append(O[i].copy())
            if np.allclose(O[i], self.goals[i]):
                return np.asarray(pts)
            if np.allclose(O[i], P[i]):
                raise ValueError(f"roadmap: robot {i} is stuck at {tuple(P[i])}")
            P[i] = O[i]
        raise ValueError(f"roadmap: robot {i} did not reach its goal in {max_len} waypoints")

    def summary(self) -> dict:
        return {
            "nodes": int(len(self.nodes)),
            "edges": self.edges,
            "clearance": self.clearance,
            "node_distance": self.node_distance,
        }
