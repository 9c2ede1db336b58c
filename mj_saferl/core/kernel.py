"""The compiled episode kernel (numba): Algorithm 1, MuJoCo stepping and the safety audit in one loop.

This is the only implementation of the controller's arithmetic; ``potential``, ``critic``, ``controller``
and ``audit`` call into it. Robot i's work (lines 2-4 of Algorithm 1) is one call of ``_robot`` on its own
state z_i, its weights W^_i and dV_ii/dp_i from the neighbours j with ||p_i - p_j|| <= R.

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
 N_CTRL, EXTERNAL, DRIVE_UNICYCLE, END_WHEN_REACHED, EXTRAP_N, EXTRAP_Q) = range(15)
# parameters prm[...]
R_, SMALL_R, ALPHA, F_, MARGIN, DT, TIMESTEP, GOAL_RADIUS, VMAX, REACH_TOL, WMAX, ALPHA_EXT = range(12)
# prm[EXTRAP0 + EXTRAP_W * k ...]: extrapolation state k of the learning law "extrapolated" (see extrapolation_set)
EXTRAP0, EXTRAP_W = 12, 6
BAD_STATE, BAD_CONTROL, BAD_WEIGHTS, BAD_MUJOCO = 0, 1, 2, 3


def pack(n, R, r, alpha, F, stabiliser, margin, switch_applied, heading_fixed, learn, dt, timestep=0.0,
         goal_radius=0.0, vmax=None, removes=False, stop_on_violation=False, substeps=1, log_every=1, n_ctrl=0,
         external=False, drive_unicycle=False, end_when_reached=False, reach_tolerance=0.0, turn_rate_max=None,
         extrapolation=None, extrapolation_gain=1.0, extrapolation_per_step=None):
    """The (prm, fl) arrays the kernel functions read (units: m, s).

    extrapolation: None for the paper's learning law (23) on the trajectory only, or the (P, 6) states of
    ``extrapolation_set`` at which the law "extrapolated" also evaluates (22), (23) and the stabiliser, with the
    learning rate alpha * extrapolation_gain; extrapolation_per_step (1 .. P, None = P) of them per control step,
    in turn (control step k evaluates states k q .. k q + q - 1 mod P): the average over P / q steps is the
    average over all P at a fraction of the cost."""
    ext = np.zeros((0, EXTRAP_W)) if extrapolation is None else np.asarray(extrapolation, dtype=float)
    if ext.ndim != 2 or ext.shape[1] != EXTRAP_W:
        raise ValueError(f"extrapolation: got shape {ext.shape}, expected (P, {EXTRAP_W}) from extrapolation_set")
    fl = np.zeros(15, np.int64)
    fl[EXTRAP_N] = len(ext)
    q = len(ext) if extrapolation_per_step is None else int(extrapolation_per_step)
    if len(ext) and not 1 <= q <= len(ext):
        raise ValueError(f"extrapolation_per_step: got {extrapolation_per_step!r}, expected 1 .. {len(ext)}")
    fl[EXTRAP_Q] = q
    fl[DYN_N], fl[STABILISER], fl[SWITCH_APPLIED], fl[HEADING_FIXED] = n, stabiliser, switch_applied, heading_fixed
    fl[LEARN], fl[REMOVES], fl[STOP_ON_VIOLATION] = learn, removes, stop_on_violation
    fl[SUBSTEPS], fl[LOG_EVERY], fl[N_CTRL], fl[EXTERNAL], fl[DRIVE_UNICYCLE] = (substeps, log_every, n_ctrl,
                                                                                external, drive_unicycle)
    fl[END_WHEN_REACHED] = end_when_reached
    prm = np.zeros(EXTRAP0 + EXTRAP_W * len(ext))
    prm[EXTRAP0:] = ext.ravel()
    prm[ALPHA_EXT] = alpha * extrapolation_gain
    prm[R_], prm[SMALL_R], prm[ALPHA], prm[F_], prm[MARGIN] = R, r, alpha, F, margin
    prm[REACH_TOL] = reach_tolerance
    prm[DT], prm[TIMESTEP], prm[GOAL_RADIUS] = dt, timestep, goal_radius
    prm[VMAX] = np.inf if vmax is None else vmax
    prm[WMAX] = np.inf if turn_rate_max is None else turn_rate_max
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


# -- one robot's critic, per model: the quadratic basis (14) written out -----------------------
#
# integrator: z~ = (x, y) = p - p^d, phi = [x^2, xy, y^2], g = I, f = 0.
# unicycle (Section IV-B): z = (x, y, cos th, sin th), z~ = z - z^d = (x, y, c, s), phi = the 10 products
# z~_a z~_b (a <= b, row-major: x^2, xy, xc, xs, y^2, yc, ys, c^2, cs, s^2), f = 0 and
# g(z) = [[C, 0], [S, 0], [0, -S], [0, C]] with C, S = cos th, sin th of the robot's own heading.
# Scalars and small tuples only: these run N times per control step.

@nb.njit(cache=True, inline="always")
def _grad2(W, i, x, y):
    """dphi(z~)^T W^_i, the gradient of V^ = W^T phi (19)."""
    return 2.0 * W[i, 0] * x + W[i, 1] * y, W[i, 1] * x + 2.0 * W[i, 2] * y


@nb.njit(cache=True, inline="always")
def _dphi_v2(x, y, v0, v1):
    """dphi(z~) v."""
    return 2.0 * x * v0, x * v1 + y * v0, 2.0 * y * v1


@nb.njit(cache=True, inline="always")
def _grad4(W, i, x, y, c, s):
    w = W[i]
    return (2.0 * w[0] * x + w[1] * y + w[2] * c + w[3] * s,
            w[1] * x + 2.0 * w[4] * y + w[5] * c + w[6] * s,
            w[2] * x + w[5] * y + 2.0 * w[7] * c + w[8] * s,
            w[3] * x + w[6] * y + w[8] * c + 2.0 * w[9] * s)


@nb.njit(cache=True, inline="always")
def _dphi_v4(x, y, c, s, v0, v1, v2, v3):
    return (2.0 * x * v0, x * v1 + y * v0, x * v2 + c * v0, x * v3 + s * v0, 2.0 * y * v1,
            y * v2 + c * v1, y * v3 + s * v1, 2.0 * c * v2, c * v3 + s * v2, 2.0 * s * v3)


@nb.njit(cache=True, inline="always")
def _learn(W, i, sig, e, m, alpha, F, wdot):
    """(23): W' = -alpha (sigma / m^2) e - alpha F W;  m = ||sigma||^2 + 1 (given)."""
    c = -alpha * e / (m * m)
    for k in range(len(sig)):
        wdot[k] = c * sig[k] - alpha * F * W[i, k]


@nb.njit(cache=True, inline="always")
def terms_integrator(x, y, W, i, u0, u1, alpha, F, stabiliser, margin, sigma, wdot):
    """Robot i's Bellman residual (22), learning law (23) and Section IV stabiliser; returns (e, m, Upsilon).

    (x, y) = z~; (u0, u1) = u^, the control the switch judges. Writes sigma and W_dot (3,)."""
    gx, gy = _grad2(W, i, x, y)                               # dphi^T W  (= g^T dphi^T W, g = I)
    e = x * x + y * y - 0.25 * (gx * gx + gy * gy)            # (22) with f = 0
    sg = _dphi_v2(x, y, -0.5 * gx, -0.5 * gy)                 # sigma = dphi (f - 1/2 g g^T dphi^T W)
    m = 1.0 + sg[0] * sg[0] + sg[1] * sg[1] + sg[2] * sg[2]
    sigma[0], sigma[1], sigma[2] = sg
    _learn(W, i, sigma, e, m, alpha, F, wdot)
    ups = 0.0
    if stabiliser:   # K = z~^T z~, dK = 2 z~; Upsilon = 0 iff dK^T (f + g u^) < -c ||dK||^2
        if 2.0 * (x * u0 + y * u1) + margin * 4.0 * (x * x + y * y) >= 0.0:
            ups = 1.0
            st = _dphi_v2(x, y, 2.0 * x, 2.0 * y)             # dphi g g^T dK
            for k in range(3):
                wdot[k] += 0.5 * alpha * st[k]                # + alpha/2 Upsilon dphi g g^T dK
    return e, m, ups


@nb.njit(cache=True, inline="always")
def terms_unicycle(x, y, c, s, C, S, W, i, u0, u1, alpha, F, stabiliser, margin, sigma, wdot):
    """As terms_integrator for the unicycle: z~ = (x, y, c, s), heading cos/sin (C, S); sigma, W_dot (10,)."""
    g0, g1, g2, g3 = _grad4(W, i, x, y, c, s)                 # dphi^T W
    a0, a1 = C * g0 + S * g1, C * g3 - S * g2                 # g^T dphi^T W
    e = x * x + y * y + c * c + s * s - 0.25 * (a0 * a0 + a1 * a1)   # (22) with f = 0
    sg = _dphi_v4(x, y, c, s, -0.5 * C * a0, -0.5 * S * a0, 0.5 * S * a1, -0.5 * C * a1)   # -1/2 dphi g g^T dphi^T W
    m = 1.0
    for k in range(10):
        sigma[k] = sg[k]
        m += sg[k] * sg[k]
    _learn(W, i, sigma, e, m, alpha, F, wdot)
    ups = 0.0
    if stabiliser:   # dK = 2 z~; dK^T g u^ = 2 (x C u0 + y S u0 - c S u1 + s C u1)
        decay = 2.0 * ((x * C + y * S) * u0 + (s * C - c * S) * u1)
        if decay + margin * 4.0 * (x * x + y * y + c * c + s * s) >= 0.0:
            ups = 1.0
            b0, b1 = 2.0 * (C * x + S * y), 2.0 * (C * s - S * c)   # g^T dK
            st = _dphi_v4(x, y, c, s, C * b0, S * b0, -S * b1, C * b1)
            for k in range(10):
                wdot[k] += 0.5 * alpha * st[k]
    return e, m, ups


@nb.njit(cache=True, inline="always")
def _control2(W, i, x, y, gvx, gvy):
    """(21): u = -1/2 g^T (dphi^T W^ + dV_ii/dz~), dV_ii/dp = (gvx, gvy); 0 gives the goal controller (20)."""
    gx, gy = _grad2(W, i, x, y)
    return -0.5 * (gx + gvx), -0.5 * (gy + gvy)


@nb.njit(cache=True, inline="always")
def _control4(W, i, x, y, c, s, C, S, gvx, gvy):
    g0, g1, g2, g3 = _grad4(W, i, x, y, c, s)
    g0 += gvx                                                 # V_ii depends on the position part only
    g1 += gvy
    return -0.5 * (C * g0 + S * g1), -0.5 * (C * g3 - S * g2)


# -- Bellman-error extrapolation (concurrent learning; Kamalapurkar, Walters & Dixon, Automatica 2016) ----
#
# On a straight path sigma(s v) = s^2 sigma(v): the on-trajectory information int sigma sigma^T / m^2 has rank 1
# and W^ freezes wherever the transient left it. With its own model only (f_i, g_i, its own goal), robot i also
# evaluates the residual (22), the gradient term of (23) and the stabiliser at P fixed states z_k around its own
# goal and adds their average. The stabiliser is judged on the goal controller (20) at z_k (no neighbour is
# sensed there). The Bellman term alone has spurious equilibria: at W^ = [a, 0, 0] (integrator) the policy never
# acts in y, so sigma = dphi(-1/2 g g^T dphi^T W^) has no y^2 component and w_2 never moves; the stabiliser
# at the z_k, where (20) fails to decrease K, is what pushes W^ out of them.

EXTRAP_GOLDEN = np.pi * (3.0 - np.sqrt(5.0))   # rad, the unicycle's heading step between extrapolation states


def extrapolation_set(n: int, points: int, radius: float) -> np.ndarray:
    """The (P, 6) extrapolation states of a robot, relative to its own goal: rows (x, y, C, S, cb, sb) with
    (x, y) = p_k - p^d (m), (C, S) = cos, sin of the heading, (cb, sb) the unit vector from p_k to the goal
    (the bearing q^d of heading_mode "bearing").

    integrator (n = 2): (x, y) = radius (cos a_k, sin a_k), a_k = k pi / P (half a circle: phi(-z) = phi(z)).
    unicycle (n = 4): a_k = 2 pi k / P and headings th_k = k * EXTRAP_GOLDEN (the golden angle, so that
    every P gives headings spread over the circle and not aligned with the positions)."""
    if points < 1 or not radius > 0:
        raise ValueError(f"extrapolation: got points = {points!r}, radius = {radius!r}, expected points >= 1 and "
                         "radius > 0")
    k = np.arange(points)
    a = k * np.pi / points if n == 2 else 2 * np.pi * k / points
    th = np.zeros(points) if n == 2 else k * EXTRAP_GOLDEN
    return np.column_stack([radius * np.cos(a), radius * np.sin(a), np.cos(th), np.sin(th), -np.cos(a), -np.sin(a)])


@nb.njit(cache=True, inline="always")
def extrapolate(n, i, W, prm, P, k0, q, cdf, sdf, heading_fixed, alpha, stabiliser, margin, sig_k, w_k, wdot):
    """alpha: the extrapolation's learning rate (prm[ALPHA_EXT]); the q states k0 .. k0 + q - 1 (mod P) of prm:
    wdot += (1/q) sum_k [ -alpha sigma_k e_k / m_k^2 + alpha/2 Upsilon_k dphi_k g_k g_k^T dK_k ]  ((22), (23)
    and the Section IV stabiliser at the extrapolation states z_k of prm, Upsilon_k judged on (20) at z_k).

    Reads only robot i's weights W[i] and its own model (the per-state terms functions); (cdf, sdf) is the
    fixed goal heading's cos, sin (heading_fixed). sig_k, w_k: (eta,) scratch. Returns the mean e_k^2."""
    inv = 1.0 / q
    e2 = 0.0
    for j in range(q):
        k = (k0 + j) % P
        b = EXTRAP0 + EXTRAP_W * k
        x, y = prm[b], prm[b + 1]
        if n == 2:
            u0, u1 = _control2(W, i, x, y, 0.0, 0.0)                          # (20) at z_k
            e, _, _ = terms_integrator(x, y, W, i, u0, u1, alpha, 0.0, stabiliser, margin, sig_k, w_k)
        else:
            C, S = prm[b + 2], prm[b + 3]
            cd, sd = (cdf, sdf) if heading_fixed else (prm[b + 4], prm[b + 5])
            c, s = C - cd, S - sd                                             # z~_k = z_k - z^d
            u0, u1 = _control4(W, i, x, y, c, s, C, S, 0.0, 0.0)
            e, _, _ = terms_unicycle(x, y, c, s, C, S, W, i, u0, u1, alpha, 0.0, stabiliser, margin, sig_k, w_k)
        e2 += e * e
        for j in range(len(w_k)):
            wdot[j] += inv * w_k[j]
    return e2 * inv


@nb.njit(cache=True)
def _robot(n, i, px, py, th, gx_goal, gy_goal, goal_th, heading_fixed, W, gvx, gvy, applied, alpha, F, stabiliser,
           margin, learn, dt, sigma, wdot, prm, P, k0, q, sig_k, w_k):
    """Algorithm 1, lines 3-4, for robot i: the error z~, (23) on W^_i (Euler step dt when learn), then (21).
    With P > 0 extrapolation states in prm, (23) also averages over q of them from k0 on (``extrapolate``).
    Returns u_i = (u0, u1)."""
    x, y, c, s, C, S = _error(n, px, py, th, gx_goal, gy_goal, goal_th, heading_fixed)   # z~ = z - z^d
    if n == 2:
        u0, u1 = _control2(W, i, x, y, gvx, gvy) if applied else _control2(W, i, x, y, 0.0, 0.0)  # u^: (21) or (20)
        terms_integrator(x, y, W, i, u0, u1, alpha, F, stabiliser, margin, sigma, wdot)
    else:
        u0, u1 = (_control4(W, i, x, y, c, s, C, S, gvx, gvy) if applied
                  else _control4(W, i, x, y, c, s, C, S, 0.0, 0.0))
        terms_unicycle(x, y, c, s, C, S, W, i, u0, u1, alpha, F, stabiliser, margin, sigma, wdot)
    if P > 0:
        cdf, sdf = (np.cos(goal_th), np.sin(goal_th)) if (n == 4 and heading_fixed) else (1.0, 0.0)
        extrapolate(n, i, W, prm, P, k0, q, cdf, sdf, heading_fixed, prm[ALPHA_EXT], stabiliser, margin, sig_k, w_k,
                    wdot)
    if learn:
        for k in range(W.shape[1]):
            W[i, k] += dt * wdot[k]                            # line 3: Euler step of (23)
    if n == 2:                                                 # line 4: (21) with the updated W^
        u0, u1 = _control2(W, i, x, y, gvx, gvy)
    else:
        u0, u1 = _control4(W, i, x, y, c, s, C, S, gvx, gvy)
    return u0, u1


@nb.njit(cache=True)
def critic_terms_all(n, z, zt, W, u_switch, alpha, F, stabiliser, margin, use_switch, prm, goal_th, heading_fixed):
    """(e, m, Upsilon, sigma, W_dot) of every row without a learning step (tests, critic.critic_terms).

    z (N, n) states, zt (N, n) errors, W (N, eta); u_switch (N, 2) is judged when use_switch, else the
    goal controller (20). prm: a pack() array; its extrapolation states (if any, all P) add their average to W_dot
    (goal_th (N,) radians: the fixed goal headings when heading_fixed)."""
    N, eta = W.shape
    e, m, ups = np.empty(N), np.empty(N), np.empty(N)
    sigma, wdot = np.empty((N, eta)), np.empty((N, eta))
    P = (len(prm) - EXTRAP0) // EXTRAP_W
    sig_k, w_k = np.empty(eta), np.empty(eta)
    for i in range(N):
        if n == 2:
            x, y = zt[i, 0], zt[i, 1]
            u0, u1 = (u_switch[i, 0], u_switch[i, 1]) if use_switch else _control2(W, i, x, y, 0.0, 0.0)
            e[i], m[i], ups[i] = terms_integrator(x, y, W, i, u0, u1, alpha, F, stabiliser, margin, sigma[i], wdot[i])
        else:
            x, y, c, s, C, S = zt[i, 0], zt[i, 1], zt[i, 2], zt[i, 3], z[i, 2], z[i, 3]
            u0, u1 = ((u_switch[i, 0], u_switch[i, 1]) if use_switch
                      else _control4(W, i, x, y, c, s, C, S, 0.0, 0.0))
            e[i], m[i], ups[i] = terms_unicycle(x, y, c, s, C, S, W, i, u0, u1, alpha, F, stabiliser, margin,
                                                sigma[i], wdot[i])
        if P > 0:
            cdf, sdf = (np.cos(goal_th[i]), np.sin(goal_th[i])) if (n == 4 and heading_fixed) else (1.0, 0.0)
            extrapolate(n, i, W, prm, P, 0, P, cdf, sdf, heading_fixed, prm[ALPHA_EXT], stabiliser, margin, sig_k,
                        w_k, wdot[i])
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
    # counting sort: robots and their positions in cell order (contiguous per cell)
    fill = start[:-1].copy()
    order = np.empty(na, np.int64)
    ps = np.empty((na, 2))
    for a in range(na):
        t = fill[cell[a]]
        order[t] = idx[a]
        ps[t, 0], ps[t, 1] = p[idx[a], 0], p[idx[a], 1]
        fill[cell[a]] += 1
    cnt = _grid_scan(ps, order, start, gx, gy, r2, pi, pj, pd)
    if cnt > len(pi):   # full: the arrays never change inside the scan (cheaper loop), so grow and scan again
        pi, pj, pd = np.empty(2 * cnt, np.int64), np.empty(2 * cnt, np.int64), np.empty(2 * cnt)
        cnt = _grid_scan(ps, order, start, gx, gy, r2, pi, pj, pd)
    return (idx, pi, pj, pd), cnt


@nb.njit(cache=True, inline="always")
def _scan_cell(ps, order, s, t0, t1, r2, pi, pj, pd, cnt):
    """Pairs of sorted robot s with sorted robots t0 .. t1 - 1 within sqrt(r2); stores while there is room."""
    xi, yi = ps[s, 0], ps[s, 1]
    for t in range(t0, t1):
        dx, dy = xi - ps[t, 0], yi - ps[t, 1]
        d2 = dx * dx + dy * dy
        if d2 <= r2:
            if cnt < len(pi):
                i, j = order[s], order[t]
                pi[cnt], pj[cnt], pd[cnt] = min(i, j), max(i, j), np.sqrt(d2)
            cnt += 1
    return cnt


@nb.njit(cache=True)
def _grid_scan(ps, order, start, gx, gy, r2, pi, pj, pd):
    """Every pair once: each robot against the rest of its cell and the 4 cells ahead of it
    ((x, y+1), (x+1, y-1..y+1)); returns the count."""
    cnt = 0
    for c in range(gx * gy):
        c0, c1 = start[c], start[c + 1]
        if c0 == c1:
            continue
        cx, cy = c // gy, c % gy
        for s in range(c0, c1):
            cnt = _scan_cell(ps, order, s, s + 1, c1, r2, pi, pj, pd, cnt)
            if cy + 1 < gy:
                cnt = _scan_cell(ps, order, s, start[c + 1], start[c + 2], r2, pi, pj, pd, cnt)
            if cx + 1 < gx:
                lo, hi = (cx + 1) * gy + max(cy - 1, 0), (cx + 1) * gy + min(cy + 1, gy - 1)
                cnt = _scan_cell(ps, order, s, start[lo], start[hi + 1], r2, pi, pj, pd, cnt)
    return cnt


@nb.njit(cache=True)
def potential_gradient(p, active, pi, pj, pd, cnt, R, r, V, gV):
    """V_ii = sum_j V_ij of (10) and dV_ii/dp_i over the pairs of active robots within R (Algorithm 1,
    line 2: robot i senses only those); returns the index of a pair with d <= r (where (10) is undefined)
    or -1. V (N,), gV (N, 2) are overwritten."""
    V[:] = 0.0
    gV[:] = 0.0
    for k in range(cnt):
        d = pd[k]
        i, j = pi[k], pj[k]
        if d > R or not (active[i] and active[j]):
            continue
        if d <= r:
            return k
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


@nb.njit(cache=True, inline="always")
def _error(n, px, py, th, gx, gy, goal_th, heading_fixed):
    """z~ = z - z^d of one robot as (x, y, c, s) (c = s = 0 for the integrator) and its heading's (C, S).
    Unicycle q^d: the bearing from p to the goal, or the fixed goal heading."""
    if n == 2:
        return px - gx, py - gy, 0.0, 0.0, 1.0, 0.0
    if heading_fixed:
        cd, sd = np.cos(goal_th), np.sin(goal_th)
    else:   # the unit vector to the goal (= cos, sin of its bearing; (1, 0) at the goal, as atan2(0, 0) = 0)
        dx, dy = gx - px, gy - py
        d = np.sqrt(dx * dx + dy * dy)
        cd, sd = (dx / d, dy / d) if d > 0.0 else (1.0, 0.0)
    C, S = np.cos(th), np.sin(th)
    return px - gx, py - gy, C - cd, S - sd, C, S


@nb.njit(cache=True)
def critic_step(p, th, active, goals, goal_th, W, u, prm, fl, gV, V, ist, fst, ws):
    """Algorithm 1 for every active robot: sense neighbours inside R (line 2), update W^_i by (23)
    (line 3), compute (21) (line 4). Inactive rows get u = 0 and keep W. Returns a status code
    (UNDEFINED if a sensed pair is within r, with the pair in ist[FIRST_I/J] and distance in fst[BAD_D])."""
    (_, pi, pj, pd), cnt = pairs_within(p, active, prm[R_], p.shape[0] <= DENSE_MAX, ws)
    return _critic_pairs(p, th, active, goals, goal_th, W, u, prm, fl, gV, V, ist, fst, pi, pj, pd, cnt)


@nb.njit(cache=True)
def _critic_pairs(p, th, active, goals, goal_th, W, u, prm, fl, gV, V, ist, fst, pi, pj, pd, cnt):
    """critic_step on given candidate pairs (a superset of the active pairs within R)."""
    N = p.shape[0]
    k = potential_gradient(p, active, pi, pj, pd, cnt, prm[R_], prm[SMALL_R], V, gV)
    if k >= 0:
        ist[FIRST_I], ist[FIRST_J], fst[BAD_D] = pi[k], pj[k], pd[k]
        return UNDEFINED
    sigma, wdot = np.empty(W.shape[1]), np.empty(W.shape[1])
    sig_k, w_k = np.empty(W.shape[1]), np.empty(W.shape[1])
    P, q = fl[EXTRAP_N], fl[EXTRAP_Q]
    k0 = (ist[K] * q) % P if P > 0 else 0     # this control step's extrapolation states, in turn
    for i in range(N):
        if not active[i]:
            u[i, 0] = u[i, 1] = 0.0
            continue
        u[i, 0], u[i, 1] = _robot(fl[DYN_N], i, p[i, 0], p[i, 1], th[i], goals[i, 0], goals[i, 1], goal_th[i],
                                           fl[HEADING_FIXED], W, gV[i, 0], gV[i, 1], fl[SWITCH_APPLIED] == 1,
                                           prm[ALPHA], prm[F_], fl[STABILISER], prm[MARGIN], fl[LEARN], prm[DT],
                                           sigma, wdot, prm, P, k0, q, sig_k, w_k)
    return RUNNING


# -- the audit: centre and swept distance of every pair, every physics step --------------------

@nb.njit(cache=True)
def audit_step(p0, p1, active, r, R, t, ist, fst, ws, dense):
    """Audit the step p0 -> p1 (positions (N, 2)) ending at time t.

    Returns (violation count, (ws, count)): the candidate pairs at p1 it used, which are every active
    pair within R (the next control step's neighbours at these positions) and more.
    Swept distance: closest approach of the two straight segments p_i(0)->p_i(1), p_j(0)->p_j(1).
    dense: all pairs (the loop uses it up to DENSE_MAX robots); else the pairs whose centres end within
    R + reach (reach = twice the largest displacement): no other pair can violate or lower the running
    minima while they are below R (a pair's swept distance is at least its end distance - reach).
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
    radius = np.inf if dense else max(r, R) + reach
    if first:   # the step's start is a sample too
        (_, pi, pj, pd), cnt = pairs_within(p0, active, radius, dense, ws)
        for k in range(cnt):
            fst[MIN_DIST] = min(fst[MIN_DIST], pd[k])
    ws, cnt = pairs_within(p1, active, radius, dense, ws)
    _, pi, pj, pd = ws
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
    return nbad, (ws, cnt)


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
def limit(u, n, vmax, wmax):
    """The robots' own limits on the commands, in place: integrator ||u|| <= vmax (scaled onto the disc);
    unicycle |v| <= vmax, |omega| <= wmax. The actuators' ctrlrange repeats them as a backstop."""
    for i in range(u.shape[0]):
        if n == 2:
            s = np.sqrt(u[i, 0] * u[i, 0] + u[i, 1] * u[i, 1])
            if s > vmax:
                u[i, 0] *= vmax / s
                u[i, 1] *= vmax / s
        else:
            u[i, 0] = min(vmax, max(-vmax, u[i, 0]))
            u[i, 1] = min(wmax, max(-wmax, u[i, 1]))


@nb.njit(cache=True, inline="always")
def write_ctrl(ctrl, act, u, th, drive_unicycle):
    """Commands to the actuators: integrator (v_x, v_y) servos; unicycle (v, omega) -> the x/y velocity
    servos (v cos th, v sin th) (no-slip: zero velocity across the heading) and the yaw-rate servo."""
    for i in range(act.shape[0]):
        if drive_unicycle:
            ctrl[act[i, 0]] = u[i, 0] * np.cos(th[i])
            ctrl[act[i, 1]] = u[i, 0] * np.sin(th[i])
            ctrl[act[i, 2]] = u[i, 1]
        else:
            ctrl[act[i, 0]] = u[i, 0]
            ctrl[act[i, 1]] = u[i, 1]


@nb.njit(cache=True)
def _log(L_time, L_pos, L_th, L_W, L_u, L_min, L_maxerr, L_err, L_act, ist, t, p, th, W, u, active, goals,
         goal_th, n, heading_fixed, pi, pj, pd, cnt):
    """One row of the decimated log: state, weights, commands, ||z~_i||, the closest active pair among
    the candidate pairs (every pair up to DENSE_MAX robots, else those within R + reach; inf if none)."""
    s = ist[NLOG]
    N = p.shape[0]
    L_time[s] = t
    worst = 0.0
    for i in range(N):
        L_pos[s, i, 0], L_pos[s, i, 1] = p[i, 0], p[i, 1]
        if n == 4:
            L_th[s, i] = th[i]
        for c in range(W.shape[1]):
            L_W[s, i, c] = W[i, c]
        L_u[s, i, 0], L_u[s, i, 1] = u[i, 0], u[i, 1]
        L_act[s, i] = active[i]
        x, y, c, s_, _, _ = _error(n, p[i, 0], p[i, 1], th[i], goals[i, 0], goals[i, 1], goal_th[i], heading_fixed)
        e2 = x * x + y * y + c * c + s_ * s_
        L_err[s, i] = np.sqrt(e2)
        if active[i]:
            worst = max(worst, np.sqrt(e2))
    L_maxerr[s] = worst
    dmin = np.inf
    for k in range(cnt):
        if active[pi[k]] and active[pj[k]]:
            dmin = min(dmin, pd[k])
    L_min[s] = dmin
    ist[NLOG] = s + 1


@nb.njit(cache=True)
def run(k_end, mj_step, m_addr, d_addr, qpos, ctrl, sensordata, contact_adr, warnings, bad_warnings, qx, qy, qth, act,
        hull_geom,
        geom_contype, geom_conaffinity, goals, goal_th, W, active, arrival, u, p, th, p_prev, prm, fl,
        ist, fst, gV, V, L_time, L_pos, L_th, L_W, L_u, L_min, L_maxerr, L_err, L_act):
    """Control steps ist[K] .. k_end - 1 of the episode (all of them with k_end > N_CTRL).

    Per control step: arrivals (unicycles leave the scene), Algorithm 1 (unless fl[EXTERNAL]: then u is
    given and exactly one control step runs), a log row every LOG_EVERY steps and at the end, the commands,
    SUBSTEPS physics steps each audited. Returns the status: RUNNING (k_end reached), FINISHED, VIOLATION
    (stop_on_violation), NONFINITE (ist[BAD_WHAT], ist[BAD_ROBOT]; BAD_MUJOCO: one of MuJoCo's instability
    warning counters ``warnings[bad_warnings]`` went up) or UNDEFINED (a sensed pair within r).
    """
    n = fl[DYN_N]
    N = len(qx)
    dense = N <= DENSE_MAX
    _read(qpos, qx, qy, qth, n, p, th)
    # candidate pairs at the current positions: here, then from each physics step's audit
    ws, cnt = pairs_within(p, active, np.inf if dense else prm[R_], dense, workspace(N))
    while ist[K] < k_end:
        k = ist[K]
        if not read_and_arrive(qpos, qx, qy, qth, ctrl, act, hull_geom, geom_contype, geom_conaffinity, goals, active,
                               arrival, u, p, th, fl, prm, fst):
            ist[BAD_WHAT] = BAD_STATE
            return NONFINITE
        t = fst[TIME]
        any_active, all_reached = False, True
        for i in range(N):
            if active[i]:
                any_active = True
                all_reached = all_reached and ((p[i, 0] - goals[i, 0]) ** 2 + (p[i, 1] - goals[i, 1]) ** 2
                                               <= prm[REACH_TOL] ** 2)
        last = (k == fl[N_CTRL] or not any_active or ist[STOPPED] == 1
                or (fl[END_WHEN_REACHED] == 1 and all_reached))
        if not last and not fl[EXTERNAL]:
            if _critic_pairs(p, th, active, goals, goal_th, W, u, prm, fl, gV, V, ist, fst, ws[1], ws[2], ws[3],
                             cnt) == UNDEFINED:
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
        if not last:
            limit(u, n, prm[VMAX], prm[WMAX])   # the log holds the commands the actuators get
        if k % fl[LOG_EVERY] == 0 or last:
            _log(L_time, L_pos, L_th, L_W, L_u, L_min, L_maxerr, L_err, L_act, ist, t, p, th, W, u, active,
                 goals, goal_th, n, fl[HEADING_FIXED], ws[1], ws[2], ws[3], cnt)
        if last:
            return VIOLATION if ist[STOPPED] == 1 else FINISHED
        for s in range(fl[SUBSTEPS]):
            write_ctrl(ctrl, act, u, th, fl[DRIVE_UNICYCLE])   # the held command, at the current heading
            p_prev[:] = p
            mj_step(m_addr, d_addr)
            fst[TIME] = fst[TIME] + prm[TIMESTEP]
            ist[STEPS] += 1
            ist[CONTACTS] += int(sensordata[contact_adr])
            for w in bad_warnings:
                if warnings[w] > 0:
                    ist[K] += 1
                    ist[BAD_WHAT] = BAD_MUJOCO
                    return NONFINITE
            if not _read(qpos, qx, qy, qth, n, p, th):
                ist[K] += 1
                ist[BAD_WHAT] = BAD_STATE
                return NONFINITE
            nbad, (ws, cnt) = audit_step(p_prev, p, active, prm[SMALL_R], prm[R_], fst[TIME], ist, fst, ws, dense)
            if nbad and fl[STOP_ON_VIOLATION]:
                ist[STOPPED] = 1
                break
        ist[K] += 1
        if fl[EXTERNAL]:
            return RUNNING
    return RUNNING
