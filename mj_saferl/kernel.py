"""The compiled episode kernel (numba): Algorithm 1, MuJoCo stepping and the safety audit in one loop.

This is the only implementation of the controller's arithmetic; ``potential``, ``critic`` and
``controller`` call into it. Robot i's work (lines 2-4 of Algorithm 1) is one pass of ``_critic_robot``
over its own state z_i, weights W^_i and the neighbours j with ||p_i - p_j|| <= R.

Physics is stepped from inside the loop by calling MuJoCo's C function ``mj_step`` through ctypes on
the same mjModel / mjData the Python bindings hold (their ``_address``), and state is read and
commands written through the NumPy views of ``qpos`` / ``ctrl``. MuJoCo contacts are counted by a
``<contact data="found">`` sensor of the generated scene.

Neighbours come from a uniform cell grid (cell >= R, counting sort, O(N) per step); up to
``DENSE_MAX`` robots the grid is a single cell, i.e. all pairs.
"""
from __future__ import annotations

import ctypes
import glob
import os

import numba as nb
import numpy as np

DENSE_MAX = 64

# status codes of run()
RUNNING, FINISHED, VIOLATION, NONFINITE, UNDEFINED = 0, 1, 2, 3, 4
# integer state ist[...]
K, STEPS, NLOG, CONTACTS, NVIOL, NVSTEPS, STOPPED, BAD_ROBOT, BAD_WHAT, FIRST_I, FIRST_J, FIRST_KIND, AUDITED = range(13)
# float state fst[...]
TIME, MIN_DIST, MIN_SWEPT, FIRST_T, FIRST_D, BAD_D = range(6)
# flags fl[...]
(DYN_N, STABILISER, SWITCH_APPLIED, HEADING_FIXED, LEARN, REMOVES, STOP_ON_VIOLATION, SUBSTEPS, LOG_EVERY,
 N_CTRL, EXTERNAL, DRIVE_UNICYCLE) = range(12)
# parameters prm[...]
R_, SMALL_R, ALPHA, F_, MARGIN, DT, TIMESTEP, GOAL_RADIUS, VMAX = range(9)
BAD_STATE, BAD_CONTROL, BAD_WEIGHTS = 0, 1, 2


def pack(n, R, r, alpha, F, stabiliser, margin, switch_applied, heading_fixed, learn, dt, timestep=0.0,
         goal_radius=0.0, vmax=None, removes=False, stop_on_violation=False, substeps=1, log_every=1, n_ctrl=0,
         external=False, drive_unicycle=False):
    """The (prm, fl) arrays the kernel functions read (units: m, s)."""
    fl = np.zeros(12, np.int64)
    fl[DYN_N], fl[STABILISER], fl[SWITCH_APPLIED], fl[HEADING_FIXED] = n, stabiliser, switch_applied, heading_fixed
    fl[LEARN], fl[REMOVES], fl[STOP_ON_VIOLATION] = learn, removes, stop_on_violation
    fl[SUBSTEPS], fl[LOG_EVERY], fl[N_CTRL], fl[EXTERNAL], fl[DRIVE_UNICYCLE] = (substeps, log_every, n_ctrl,
                                                                                external, drive_unicycle)
    prm = np.zeros(9)
    prm[R_], prm[SMALL_R], prm[ALPHA], prm[F_], prm[MARGIN] = R, r, alpha, F, margin
    prm[DT], prm[TIMESTEP], prm[GOAL_RADIUS] = dt, timestep, goal_radius
    prm[VMAX] = np.inf if vmax is None else vmax
    return prm, fl


def state(t0: float = 0.0):
    """Fresh (ist, fst) counters: no violation yet, running minima at inf, time t0."""
    ist, fst = np.zeros(13, np.int64), np.zeros(6)
    ist[FIRST_I] = -1
    fst[TIME], fst[MIN_DIST], fst[MIN_SWEPT] = t0, np.inf, np.inf
    return ist, fst


def mj_step_function():
    """MuJoCo's ``mj_step(const mjModel*, mjData*)`` from the shared library the bindings loaded."""
    import mujoco

    here = os.path.dirname(mujoco.__file__)
    libs = sorted(glob.glob(os.path.join(here, "libmujoco.so*")) + glob.glob(os.path.join(here, "libmujoco*.dylib"))
                  + glob.glob(os.path.join(here, "mujoco.dll")))
    if not libs:
        raise ImportError(f"the MuJoCo shared library was not found next to {mujoco.__file__}")
    fn = ctypes.CDLL(libs[0]).mj_step
    fn.argtypes = [ctypes.c_uint64, ctypes.c_uint64]   # the two pointers, passed as addresses
    fn.restype = None
    return fn


def basis_indices(n: int):
    """The quadratic basis (14): term k is z_a[k] z_b[k], a <= b, row-major."""
    a, b = np.triu_indices(n)
    return a.astype(np.int64), b.astype(np.int64)


# -- dynamics (1): g(z) for the integrator (n = 2) and the unicycle in (x, y, cos, sin) (n = 4) ------

@nb.njit(cache=True)
def _gT(n, z, v, out):
    """out (2,) = g(z)^T v."""
    if n == 2:
        out[0] = v[0]
        out[1] = v[1]
    else:   # Section IV-B: g = [[c, s, 0, 0], [0, 0, -s, c]]^T
        out[0] = z[2] * v[0] + z[3] * v[1]
        out[1] = z[2] * v[3] - z[3] * v[2]


@nb.njit(cache=True)
def _g(n, z, u, out):
    """out (n,) = g(z) u."""
    if n == 2:
        out[0] = u[0]
        out[1] = u[1]
    else:
        out[0] = z[2] * u[0]
        out[1] = z[3] * u[0]
        out[2] = -z[3] * u[1]
        out[3] = z[2] * u[1]


@nb.njit(cache=True)
def _dphiT_w(ba, bb, zt, W, i, out):
    """out (n,) = dphi(z~)^T W^_i  (the gradient of V^ = W^T phi, (19)); W (N, eta), row i."""
    for a in range(len(out)):
        out[a] = 0.0
    for k in range(len(ba)):
        out[ba[k]] += W[i, k] * zt[bb[k]]
        out[bb[k]] += W[i, k] * zt[ba[k]]


@nb.njit(cache=True)
def _dphi_v(ba, bb, zt, v, out):
    """out (eta,) = dphi(z~) v."""
    for k in range(len(ba)):
        out[k] = zt[ba[k]] * v[bb[k]] + zt[bb[k]] * v[ba[k]]


# -- one robot's critic: (20)-(23) and the Section IV stabiliser -----------------------------

@nb.njit(cache=True)
def _critic_terms(n, ba, bb, z, zt, W, i, uh, alpha, F, stabiliser, margin, sigma, wdot, tmp, grad, v, gTg):
    """Robot i's Bellman residual (22), learning law (23) and stabiliser; returns (e, m, Upsilon).

    z: state (n,); zt: z~ = z - z^d; W[i]: W^_i (eta,); uh: the control u^ the switch judges (2,).
    Writes sigma (eta,) and the weights' time derivative wdot (eta,); scratch: tmp (eta,), grad, v (n,), gTg (2,).
    """
    eta = len(ba)
    _dphiT_w(ba, bb, zt, W, i, grad)                       # dphi^T W
    _gT(n, z, grad, gTg)                                   # g^T dphi^T W
    # (22) with f = 0 (both models): e = ||z~||^2 - 1/4 W^T dphi g g^T dphi^T W + W^T dphi f
    e = -0.25 * (gTg[0] * gTg[0] + gTg[1] * gTg[1])
    for a in range(n):
        e += zt[a] * zt[a]
    # sigma = dphi (f - 1/2 g g^T dphi^T W);  m = ||sigma||^2 + 1
    _g(n, z, gTg, v)
    for a in range(n):
        v[a] *= -0.5
    _dphi_v(ba, bb, zt, v, sigma)
    m = 1.0
    for k in range(eta):
        m += sigma[k] * sigma[k]
    for k in range(eta):                                   # (23): W' = -alpha sigma/m^2 e - alpha F W
        wdot[k] = -alpha * sigma[k] * (e / (m * m)) - alpha * F * W[i, k]
    ups = 0.0
    if stabiliser:
        # Section IV: K = z~^T z~, dK = 2 z~; Upsilon = 0 iff dK^T (f + g u^) < -c ||dK||^2
        _g(n, z, uh, v)
        decay = 0.0
        dkdk = 0.0
        for a in range(n):
            decay += 2.0 * zt[a] * v[a]
            dkdk += 4.0 * zt[a] * zt[a]
        if decay + margin * dkdk >= 0.0:
            ups = 1.0
            for a in range(n):
                v[a] = 2.0 * zt[a]
            _gT(n, z, v, gTg)
            _g(n, z, gTg, v)
            _dphi_v(ba, bb, zt, v, tmp)                    # dphi g g^T dK
            for k in range(eta):
                wdot[k] += 0.5 * alpha * tmp[k]            # + alpha/2 Upsilon dphi g g^T dK
    return e, m, ups


@nb.njit(cache=True)
def _control(n, ba, bb, z, zt, W, i, gx, gy, u_out, tmp):
    """(21): u = -1/2 g^T (dphi^T W^_i + dV_ii/dz~), dV_ii/dp_i = (gx, gy) (V_ii depends on the position
    part only; 0 gives the goal controller (20))."""
    _dphiT_w(ba, bb, zt, W, i, tmp)
    tmp[0] += gx
    tmp[1] += gy
    _gT(n, z, tmp, u_out)
    u_out[0] *= -0.5
    u_out[1] *= -0.5


@nb.njit(cache=True)
def critic_terms_all(n, ba, bb, z, zt, W, u_switch, alpha, F, stabiliser, margin, use_switch):
    """(e, m, Upsilon, sigma, W_dot) for every row (no learning step); u_switch (N, 2) is judged when
    use_switch, else the goal controller (20) -u^ = 1/2 g^T dphi^T W."""
    N, eta = W.shape
    e, m, ups = np.empty(N), np.empty(N), np.empty(N)
    sigma, wdot = np.empty((N, eta)), np.empty((N, eta))
    tmp, grad, v, gTg, uh = np.empty(eta), np.empty(n), np.empty(n), np.empty(2), np.empty(2)
    for i in range(N):
        if use_switch:
            uh[:] = u_switch[i]
        else:
            _control(n, ba, bb, z[i], zt[i], W, i, 0.0, 0.0, uh, grad)   # (20) = (21) without V_ii
        e[i], m[i], ups[i] = _critic_terms(n, ba, bb, z[i], zt[i], W, i, uh, alpha, F, stabiliser, margin,
                                           sigma[i], wdot[i], tmp, grad, v, gTg)
    return e, m, ups, sigma, wdot


# -- neighbours ----------------------------------------------------------------------------

@nb.njit(cache=True)
def workspace(N):
    """Scratch arrays for pairs_within: (robot index, pair i, pair j, pair distance), sized so that
    they never grow for dense N and rarely for the grid."""
    cap = N * (N - 1) // 2 if N <= DENSE_MAX else 16 * N
    cap = max(cap, 16)
    return np.empty(N, np.int64), np.empty(cap, np.int64), np.empty(cap, np.int64), np.empty(cap)


@nb.njit(cache=True)
def pairs_within(p, active, radius, dense, ws):
    """Pairs (i, j), i < j, of active robots with ||p_i - p_j|| <= radius, and their distances.

    dense: all pairs (O(N^2)); else a uniform grid of cells >= radius (O(N) for bounded density).
    radius may be inf (every pair; only with dense). ws: a workspace(N). Returns (ws, count) with the
    pairs in ws[1][:count], ws[2][:count], ws[3][:count] (ws is replaced by a larger one when full).
    """
    N = p.shape[0]
    idx, pi, pj, pd = ws
    na = 0
    for i in range(N):
        if active[i]:
            idx[na] = i
            na += 1
    cnt = 0
    if na < 2:
        return ws, 0
    r2 = radius * radius
    if dense:
        if len(pi) < na * (na - 1) // 2:
            cap = na * (na - 1) // 2
            pi, pj, pd = np.empty(cap, np.int64), np.empty(cap, np.int64), np.empty(cap)
        for a in range(na):
            i = idx[a]
            for b in range(a + 1, na):
                j = idx[b]
                dx, dy = p[i, 0] - p[j, 0], p[i, 1] - p[j, 1]
                d2 = dx * dx + dy * dy
                if d2 <= r2:
                    pi[cnt], pj[cnt], pd[cnt] = i, j, np.sqrt(d2)
                    cnt += 1
        return (idx, pi, pj, pd), cnt
    # grid: cell side h >= radius, grown until there are at most ~4 cells per robot
    x0, y0, x1, y1 = np.inf, np.inf, -np.inf, -np.inf
    for a in range(na):
        i = idx[a]
        x0, x1 = min(x0, p[i, 0]), max(x1, p[i, 0])
        y0, y1 = min(y0, p[i, 1]), max(y1, p[i, 1])
    h = max(radius, 1e-9)
    gx, gy = int((x1 - x0) / h) + 1, int((y1 - y0) / h) + 1
    while gx * gy > 4 * na + 64:
        h *= 1.5
        gx, gy = int((x1 - x0) / h) + 1, int((y1 - y0) / h) + 1
    cell = np.empty(na, np.int64)
    start = np.zeros(gx * gy + 1, np.int64)
    for a in range(na):
        i = idx[a]
        c = int((p[i, 0] - x0) / h) * gy + int((p[i, 1] - y0) / h)
        cell[a] = c
        start[c + 1] += 1
    for c in range(gx * gy):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    order = np.empty(na, np.int64)
    for a in range(na):
        order[fill[cell[a]]] = idx[a]
        fill[cell[a]] += 1
    cnt = _grid_scan(p, idx, na, cell, start, order, gy, gx, r2, pi, pj, pd)
    if cnt > len(pi):   # full: the arrays never change inside the scan (cheaper loop), so grow and scan again
        pi, pj, pd = np.empty(2 * cnt, np.int64), np.empty(2 * cnt, np.int64), np.empty(2 * cnt)
        cnt = _grid_scan(p, idx, na, cell, start, order, gy, gx, r2, pi, pj, pd)
    return (idx, pi, pj, pd), cnt


@nb.njit(cache=True)
def _grid_scan(p, idx, na, cell, start, order, gy, gx, r2, pi, pj, pd):
    """Pairs within sqrt(r2) from the 3 x 3 cells around each robot; stores while there is room, returns the count."""
    cnt = 0
    cap = len(pi)
    for a in range(na):
        i = idx[a]
        cx, cy = cell[a] // gy, cell[a] % gy
        for ox in range(max(cx - 1, 0), min(cx + 2, gx)):
            for oy in range(max(cy - 1, 0), min(cy + 2, gy)):
                c = ox * gy + oy
                for s in range(start[c], start[c + 1]):
                    j = order[s]
                    if j <= i:
                        continue
                    dx, dy = p[i, 0] - p[j, 0], p[i, 1] - p[j, 1]
                    d2 = dx * dx + dy * dy
                    if d2 <= r2:
                        if cnt < cap:
                            pi[cnt], pj[cnt], pd[cnt] = i, j, np.sqrt(d2)
                        cnt += 1
    return cnt


@nb.njit(cache=True)
def potential_gradient(p, pi, pj, pd, cnt, R, r, V, gV):
    """V_ii = sum_j V_ij of (10) and dV_ii/dp_i over the pairs; returns the index of a pair with
    d <= r (where (10) is undefined) or -1. V (N,), gV (N, 2) are overwritten."""
    V[:] = 0.0
    gV[:] = 0.0
    for k in range(cnt):
        d = pd[k]
        if d <= r:
            return k
        i, j = pi[k], pj[k]
        d2 = d * d
        s = min(0.0, (d2 - R * R) / (d2 - r * r))           # (10), before squaring
        V[i] += s * s
        V[j] += s * s
        # dV_ij/dp_i = 2 s (R^2 - r^2)/(d^2 - r^2)^2 * 2 (p_i - p_j); dV_ij/dp_j is its negative
        coef = 4.0 * s * (R * R - r * r) / ((d2 - r * r) * (d2 - r * r))
        gx, gy = coef * (p[i, 0] - p[j, 0]), coef * (p[i, 1] - p[j, 1])
        gV[i, 0] += gx
        gV[i, 1] += gy
        gV[j, 0] -= gx
        gV[j, 1] -= gy
    return -1


@nb.njit(cache=True)
def _desired(n, px, py, gx, gy, goal_th, heading_fixed, zd):
    """z^d: the goal (gx, gy), and for the unicycle the heading to it from (px, py) (bearing) or the
    fixed goal heading."""
    zd[0], zd[1] = gx, gy
    if n == 4:
        th = goal_th if heading_fixed else np.arctan2(gy - py, gx - px)
        zd[2], zd[3] = np.cos(th), np.sin(th)


@nb.njit(cache=True)
def critic_step(p, th, active, goals, goal_th, W, u, ba, bb, prm, fl, gV, V, ist, fst, ws):
    """Algorithm 1 for every active robot: sense neighbours inside R (line 2), update W^_i by (23)
    (line 3), compute (21) (line 4). Inactive rows get u = 0 and keep W. Returns a status code
    (UNDEFINED if a sensed pair is within r, with the pair in ist[FIRST_I/J] and distance in fst[BAD_D])."""
    N = p.shape[0]
    n = fl[DYN_N]
    eta = len(ba)
    (_, pi, pj, pd), cnt = pairs_within(p, active, prm[R_], N <= DENSE_MAX, ws)
    k = potential_gradient(p, pi, pj, pd, cnt, prm[R_], prm[SMALL_R], V, gV)
    if k >= 0:
        ist[FIRST_I], ist[FIRST_J], fst[BAD_D] = pi[k], pj[k], pd[k]
        return UNDEFINED
    sc = np.empty(5 * n + 3 * eta + 6)     # one allocation for every per-robot scratch vector
    z, zd, zt, grad, v = sc[:n], sc[n:2 * n], sc[2 * n:3 * n], sc[3 * n:4 * n], sc[4 * n:5 * n]
    sig, wdot, tmp = sc[5 * n:5 * n + eta], sc[5 * n + eta:5 * n + 2 * eta], sc[5 * n + 2 * eta:5 * n + 3 * eta]
    uh, gTg, ui = sc[-6:-4], sc[-4:-2], sc[-2:]
    applied = fl[SWITCH_APPLIED] == 1
    for i in range(N):
        if not active[i]:
            u[i, 0] = u[i, 1] = 0.0
            continue
        z[0], z[1] = p[i, 0], p[i, 1]
        if n == 4:
            z[2], z[3] = np.cos(th[i]), np.sin(th[i])
        _desired(n, p[i, 0], p[i, 1], goals[i, 0], goals[i, 1], goal_th[i], fl[HEADING_FIXED], zd)
        for a in range(n):
            zt[a] = z[a] - zd[a]                                         # z~ = z - z^d
        gx, gy = gV[i, 0], gV[i, 1]
        if applied:                                                         # u^: (21) ...
            _control(n, ba, bb, z, zt, W, i, gx, gy, uh, grad)
        else:                                                               # ... or (20)
            _control(n, ba, bb, z, zt, W, i, 0.0, 0.0, uh, grad)
        _critic_terms(n, ba, bb, z, zt, W, i, uh, prm[ALPHA], prm[F_], fl[STABILISER], prm[MARGIN], sig, wdot, tmp,
                      grad, v, gTg)
        if fl[LEARN]:
            for c in range(eta):
                W[i, c] += prm[DT] * wdot[c]                              # line 3: Euler step of (23)
        _control(n, ba, bb, z, zt, W, i, gx, gy, ui, grad)                 # line 4: (21)
        u[i, 0], u[i, 1] = ui[0], ui[1]
    return RUNNING


# -- the audit: centre and swept distance of every pair, every physics step --------------------

@nb.njit(cache=True)
def audit_step(p0, p1, active, r, R, t, ist, fst, ws, dense):
    """Audit the step p0 -> p1 (positions (N, 2)) ending at time t; returns its violation count.

    Swept distance: closest approach of the two straight segments p_i(0)->p_i(1), p_j(0)->p_j(1).
    dense: all pairs (the loop uses it up to DENSE_MAX robots); else the pairs whose centres end within
    max(r, min(running min distance, R)) + reach (reach = twice the largest displacement): no other pair
    can violate or lower the running minima while they are below R.
    """
    N = p1.shape[0]
    first = ist[AUDITED] == 0
    ist[AUDITED] += 1
    reach2 = 0.0
    for i in range(N):
        if active[i]:
            dx, dy = p1[i, 0] - p0[i, 0], p1[i, 1] - p0[i, 1]
            reach2 = max(reach2, dx * dx + dy * dy)
    reach = 2.0 * np.sqrt(reach2)
    radius = np.inf if dense else max(r, min(fst[MIN_DIST], R)) + reach
    if first:   # the step's start is a sample too
        (_, pi, pj, pd), cnt = pairs_within(p0, active, radius, dense, ws)
        for k in range(cnt):
            fst[MIN_DIST] = min(fst[MIN_DIST], pd[k])
    (_, pi, pj, pd), cnt = pairs_within(p1, active, radius, dense, ws)
    nbad = 0
    worst = -1
    worst_d = np.inf
    for k in range(cnt):
        i, j, dc = pi[k], pj[k], pd[k]
        fst[MIN_DIST] = min(fst[MIN_DIST], dc)
        d0x, d0y = p0[i, 0] - p0[j, 0], p0[i, 1] - p0[j, 1]
        dvx, dvy = (p1[i, 0] - p1[j, 0]) - d0x, (p1[i, 1] - p1[j, 1]) - d0y
        vv = dvx * dvx + dvy * dvy
        s = 0.0
        if vv > 0.0:
            s = min(1.0, max(0.0, -(d0x * dvx + d0y * dvy) / vv))
        cx, cy = d0x + s * dvx, d0y + s * dvy
        ds = min(np.sqrt(cx * cx + cy * cy), dc)       # the segment's end is the sample
        fst[MIN_SWEPT] = min(fst[MIN_SWEPT], ds)
        if ds <= r:
            nbad += 1
            if ds < worst_d:
                worst, worst_d = k, ds
    if nbad:
        ist[NVIOL] += nbad
        ist[NVSTEPS] += 1
        if ist[FIRST_I] < 0:
            ist[FIRST_I], ist[FIRST_J] = pi[worst], pj[worst]
            ist[FIRST_KIND] = 0 if pd[worst] <= r else 1        # 0 centre, 1 swept
            fst[FIRST_T], fst[FIRST_D] = t, worst_d
    return nbad


# -- the loop ------------------------------------------------------------------------------

@nb.njit(cache=True)
def _read(qpos, qx, qy, qth, n, p, th):
    ok = True
    for i in range(len(qx)):
        p[i, 0], p[i, 1] = qpos[qx[i]], qpos[qy[i]]
        if n == 4:
            th[i] = qpos[qth[i]]
            ok = ok and np.isfinite(th[i])
        ok = ok and np.isfinite(p[i, 0]) and np.isfinite(p[i, 1])
    return ok


@nb.njit(cache=True)
def read_and_arrive(qpos, qx, qy, qth, ctrl, act, hull_geom, geom_contype, geom_conaffinity, goals, active, arrival,
                    u, p, th, fl, prm, fst):
    """Read p, th from qpos (False if not finite); with fl[REMOVES] (Section IV-B) robots inside their goal
    region leave the scene: inactive, no contacts, commands 0."""
    if not _read(qpos, qx, qy, qth, fl[DYN_N], p, th):
        return False
    if fl[REMOVES]:
        for i in range(len(qx)):
            if active[i] and (p[i, 0] - goals[i, 0]) ** 2 + (p[i, 1] - goals[i, 1]) ** 2 <= prm[GOAL_RADIUS] ** 2:
                active[i] = False
                arrival[i] = fst[TIME]
                geom_contype[hull_geom[i]] = 0
                geom_conaffinity[hull_geom[i]] = 0
                u[i, 0] = u[i, 1] = 0.0
                for c in range(act.shape[1]):
                    ctrl[act[i, c]] = 0.0
    return True


@nb.njit(cache=True)
def write_ctrl(ctrl, act, u, th, drive_unicycle, vmax):
    """Commands to the actuators: integrator (v_x, v_y) servos; unicycle (v, omega) -> the x/y velocity
    servos (v cos th, v sin th) with |v| <= vmax (no-slip: zero lateral velocity) and the yaw-rate servo."""
    for i in range(act.shape[0]):
        if drive_unicycle:
            v = min(vmax, max(-vmax, u[i, 0]))
            ctrl[act[i, 0]] = v * np.cos(th[i])
            ctrl[act[i, 1]] = v * np.sin(th[i])
            ctrl[act[i, 2]] = u[i, 1]
        else:
            ctrl[act[i, 0]] = u[i, 0]
            ctrl[act[i, 1]] = u[i, 1]


@nb.njit(cache=True)
def _log(L_time, L_pos, L_th, L_W, L_u, L_min, L_maxerr, L_err, L_act, ist, t, p, th, W, u, active, goals,
         goal_th, n, heading_fixed, R, ws):
    """One row of the decimated log: state, weights, commands, ||z~_i||, the closest active pair."""
    s = ist[NLOG]
    N = p.shape[0]
    L_time[s] = t
    zd = np.empty(n)
    worst = 0.0
    for i in range(N):
        L_pos[s, i, 0], L_pos[s, i, 1] = p[i, 0], p[i, 1]
        if n == 4:
            L_th[s, i] = th[i]
        for c in range(W.shape[1]):
            L_W[s, i, c] = W[i, c]
        L_u[s, i, 0], L_u[s, i, 1] = u[i, 0], u[i, 1]
        L_act[s, i] = active[i]
        _desired(n, p[i, 0], p[i, 1], goals[i, 0], goals[i, 1], goal_th[i], heading_fixed, zd)
        e2 = (p[i, 0] - zd[0]) ** 2 + (p[i, 1] - zd[1]) ** 2
        if n == 4:
            e2 += (np.cos(th[i]) - zd[2]) ** 2 + (np.sin(th[i]) - zd[3]) ** 2
        L_err[s, i] = np.sqrt(e2)
        if active[i]:
            worst = max(worst, np.sqrt(e2))
    L_maxerr[s] = worst
    dense = N <= DENSE_MAX
    (_, pi, pj, pd), cnt = pairs_within(p, active, np.inf if dense else R, dense, ws)
    dmin = np.inf
    for k in range(cnt):
        dmin = min(dmin, pd[k])
    L_min[s] = dmin
    ist[NLOG] = s + 1


@nb.njit(cache=True)
def run(k_end, mj_step, m_addr, d_addr, qpos, ctrl, sensordata, contact_adr, qx, qy, qth, act, hull_geom,
        geom_contype, geom_conaffinity, goals, goal_th, W, active, arrival, u, p, th, p_prev, ba, bb, prm, fl,
        ist, fst, gV, V, L_time, L_pos, L_th, L_W, L_u, L_min, L_maxerr, L_err, L_act):
    """Control steps ist[K] .. k_end - 1 of the episode (all of them with k_end > N_CTRL).

    Per control step: arrivals (unicycles leave the scene), Algorithm 1 (unless fl[EXTERNAL]: then u is
    given and exactly one control step runs), a log row every LOG_EVERY steps and at the end, the commands,
    SUBSTEPS physics steps each audited. Returns the status: RUNNING (k_end reached), FINISHED, VIOLATION
    (stop_on_violation), NONFINITE (ist[BAD_WHAT], ist[BAD_ROBOT]) or UNDEFINED (a sensed pair within r).
    """
    n = fl[DYN_N]
    N = len(qx)
    ws = workspace(N)
    while ist[K] < k_end:
        k = ist[K]
        if not read_and_arrive(qpos, qx, qy, qth, ctrl, act, hull_geom, geom_contype, geom_conaffinity, goals, active,
                               arrival, u, p, th, fl, prm, fst):
            ist[BAD_WHAT] = BAD_STATE
            return NONFINITE
        t = fst[TIME]
        any_active = False
        for i in range(N):
            any_active = any_active or active[i]
        last = k == fl[N_CTRL] or not any_active or ist[STOPPED] == 1
        if not last and not fl[EXTERNAL]:
            if critic_step(p, th, active, goals, goal_th, W, u, ba, bb, prm, fl, gV, V, ist, fst, ws) == UNDEFINED:
                return UNDEFINED
            for i in range(N):
                for c in range(2):
                    if not np.isfinite(u[i, c]):
                        ist[BAD_WHAT], ist[BAD_ROBOT] = BAD_CONTROL, i
                        return NONFINITE
                for c in range(W.shape[1]):
                    if not np.isfinite(W[i, c]):
                        ist[BAD_WHAT], ist[BAD_ROBOT] = BAD_WEIGHTS, i
                        return NONFINITE
        if k % fl[LOG_EVERY] == 0 or last:
            _log(L_time, L_pos, L_th, L_W, L_u, L_min, L_maxerr, L_err, L_act, ist, t, p, th, W, u, active,
                 goals, goal_th, n, fl[HEADING_FIXED], prm[R_], ws)
        if last:
            return VIOLATION if ist[STOPPED] == 1 else FINISHED
        for s in range(fl[SUBSTEPS]):
            write_ctrl(ctrl, act, u, th, fl[DRIVE_UNICYCLE], prm[VMAX])   # the held command, at the current heading
            p_prev[:] = p
            mj_step(m_addr, d_addr)
            fst[TIME] = fst[TIME] + prm[TIMESTEP]
            ist[STEPS] += 1
            ist[CONTACTS] += int(sensordata[contact_adr])
            if not _read(qpos, qx, qy, qth, n, p, th):
                ist[K] += 1
                ist[BAD_WHAT] = BAD_STATE
                return NONFINITE
            nbad = audit_step(p_prev, p, active, prm[SMALL_R], prm[R_], fst[TIME], ist, fst, ws, N <= DENSE_MAX)
            if nbad and fl[STOP_ON_VIOLATION]:
                ist[STOPPED] = 1
                break
        ist[K] += 1
        if fl[EXTERNAL]:
            return RUNNING
    return RUNNING
