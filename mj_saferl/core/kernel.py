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
 N_CTRL, EXTERNAL, DRIVE_UNICYCLE, END_WHEN_REACHED, SATURATE) = range(14)
# parameters prm[...]
R_, SMALL_R, ALPHA, F_, MARGIN, DT, TIMESTEP, GOAL_RADIUS, VMAX, REACH_TOL, WMAX, K_ROT, Q_W = range(13)
BAD_STATE, BAD_CONTROL, BAD_WEIGHTS, BAD_MUJOCO = 0, 1, 2, 3
ROT_FADE = 0.3   # rotation_gate: the roundabout fades out once the goal lies this far (sine) left of the neighbours


def pack(n, R, r, alpha, F, stabiliser, margin, switch_applied, heading_fixed, learn, dt, timestep=0.0,
         goal_radius=0.0, vmax=None, removes=False, stop_on_violation=False, substeps=1, log_every=1, n_ctrl=0,
         external=False, drive_unicycle=False, end_when_reached=False, reach_tolerance=0.0, turn_rate_max=None,
         saturate=False, rotation_gain=0.0, state_weight=1.0):
    """The (prm, fl) arrays the kernel functions read (units: m, s). saturate: the saturation-aware
    critic (bounds vmax, turn_rate_max as its lambda; state cost state_weight ||z~||^2); rotation_gain: k of the
    gyroscopic term."""
    fl = np.zeros(14, np.int64)
    fl[DYN_N], fl[STABILISER], fl[SWITCH_APPLIED], fl[HEADING_FIXED] = n, stabiliser, switch_applied, heading_fixed
    fl[LEARN], fl[REMOVES], fl[STOP_ON_VIOLATION] = learn, removes, stop_on_violation
    fl[SUBSTEPS], fl[LOG_EVERY], fl[N_CTRL], fl[EXTERNAL], fl[DRIVE_UNICYCLE] = (substeps, log_every, n_ctrl,
                                                                                external, drive_unicycle)
    fl[END_WHEN_REACHED] = end_when_reached
    fl[SATURATE] = saturate
    prm = np.zeros(13)
    prm[K_ROT], prm[Q_W] = rotation_gain, state_weight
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


@nb.njit(cache=True)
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


@nb.njit(cache=True)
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


# -- the saturation-aware critic (Abu-Khalaf & Lewis 2005) and the gyroscopic term --------------
#
# Input cost U(u) = 2 int_0^u lam atanh(v / lam) dv per channel instead of u^T u (docs/saturation.md):
# the minimiser of U(u) + a^T u, a = g^T dV/dz~, is u = -lam tanh(a / (2 lam))  (the saturated (21)),
# and the minimum is -2 lam^2 ln cosh(a / (2 lam)), so the Bellman residual (22) becomes
#   e = z~^T z~ + dV^T f - 2 sum_c lam_c^2 ln cosh(a_c / (2 lam_c))                      (22s)
# with de/dW = dphi (f + g u^)  (the paper's sigma, at the saturated u^) for law (23).
# The integrator's disc ||u|| <= lam uses the radial form: U depends on ||u|| only, u = -lam tanh(||a|| /
# (2 lam)) a / ||a||, minimum -2 lam^2 ln cosh(||a|| / (2 lam)). lam = inf gives the paper's terms.
# Every function takes (state, W, lam) and nothing of the loop, so other learning laws can call them.

@nb.njit(cache=True, inline="always")
def _lncosh(x):
    """ln cosh x without overflow (large |x|) or cancellation (small |x|: log1p(2 sinh^2(x / 2)))."""
    ax = abs(x)
    if ax < 1.0:
        sh = np.sinh(0.5 * ax)
        return np.log1p(2.0 * sh * sh)
    return ax + np.log1p(np.exp(-2.0 * ax)) - np.log(2.0)


@nb.njit(cache=True, inline="always")
def _sat1(a, lam):
    """One channel of the saturated (21): -lam tanh(a / (2 lam)); -a / 2 for lam = inf."""
    if lam == np.inf:
        return -0.5 * a
    return -lam * np.tanh(a / (2.0 * lam))


@nb.njit(cache=True, inline="always")
def _hmin1(a, lam):
    """min_u U(u) + a u of one channel: -2 lam^2 ln cosh(a / (2 lam)); -a^2 / 4 for lam = inf."""
    if lam == np.inf:
        return -0.25 * a * a
    return -2.0 * lam * lam * _lncosh(a / (2.0 * lam))


@nb.njit(cache=True, inline="always")
def _sat_radial(a0, a1, lam):
    """The radial saturated (21) on the disc ||u|| <= lam: -lam tanh(||a|| / (2 lam)) a / ||a||."""
    n = np.sqrt(a0 * a0 + a1 * a1)
    if lam == np.inf:
        return -0.5 * a0, -0.5 * a1
    if n == 0.0:
        return 0.0, 0.0
    c = -lam * np.tanh(n / (2.0 * lam)) / n
    return c * a0, c * a1


@nb.njit(cache=True, inline="always")
def _sat_radial_jac(a0, a1, lam):
    """M = -d u / d a of _sat_radial (symmetric 2x2 as m00, m01, m11): 1/2 sech^2(rho) a^ a^T +
    (lam tanh(rho) / ||a||) (I - a^ a^T), rho = ||a|| / (2 lam); 1/2 I for lam = inf or a = 0."""
    n = np.sqrt(a0 * a0 + a1 * a1)
    if lam == np.inf or n == 0.0:
        return 0.5, 0.0, 0.5
    rho = n / (2.0 * lam)
    th = np.tanh(rho)
    radial, tangential = 0.5 * (1.0 - th * th), lam * th / n
    h0, h1 = a0 / n, a1 / n
    return (radial * h0 * h0 + tangential * h1 * h1, (radial - tangential) * h0 * h1,
            radial * h1 * h1 + tangential * h0 * h0)


@nb.njit(cache=True)
def terms_integrator_sat(x, y, W, i, lam, u0, u1, alpha, F, stabiliser, margin, sigma, wdot, q=1.0):
    """terms_integrator for the input cost U (radial, ||u|| <= lam) and state cost q ||z~||^2: (22s), (23),
    the stabiliser.

    (x, y) = z~; (u0, u1) = the control the switch judges. Writes sigma, W_dot (3,); returns (e, m, Upsilon)."""
    a0, a1 = _grad2(W, i, x, y)                               # a = g^T dphi^T W (g = I)
    e = q * (x * x + y * y) + _hmin1(np.sqrt(a0 * a0 + a1 * a1), lam)   # (22s), f = 0
    s0, s1 = _sat_radial(a0, a1, lam)                         # u^ = the saturated goal control
    sg = _dphi_v2(x, y, s0, s1)                               # sigma = de/dW = dphi (f + g u^)
    m = 1.0 + sg[0] * sg[0] + sg[1] * sg[1] + sg[2] * sg[2]
    sigma[0], sigma[1], sigma[2] = sg
    _learn(W, i, sigma, e, m, alpha, F, wdot)                 # (23)
    ups = 0.0
    if stabiliser:   # as terms_integrator; -d(dK^T g u^)/dW = dphi g M g^T dK
        if 2.0 * (x * u0 + y * u1) + margin * 4.0 * (x * x + y * y) >= 0.0:
            ups = 1.0
            m00, m01, m11 = _sat_radial_jac(a0, a1, lam)
            b0, b1 = 2.0 * x, 2.0 * y                         # g^T dK
            st = _dphi_v2(x, y, m00 * b0 + m01 * b1, m01 * b0 + m11 * b1)
            for k in range(3):
                wdot[k] += alpha * st[k]                      # lam = inf: M = I/2, the paper's term
    return e, m, ups


@nb.njit(cache=True)
def terms_unicycle_sat(x, y, c, s, C, S, W, i, lam_v, lam_w, u0, u1, alpha, F, stabiliser, margin, sigma, wdot,
                       q=1.0):
    """terms_unicycle for the input cost U per channel (|v| <= lam_v, |omega| <= lam_w) and state cost
    q ||z~||^2; sigma, W_dot (10,)."""
    g0, g1, g2, g3 = _grad4(W, i, x, y, c, s)
    a0, a1 = C * g0 + S * g1, C * g3 - S * g2                 # g^T dphi^T W
    e = q * (x * x + y * y + c * c + s * s) + _hmin1(a0, lam_v) + _hmin1(a1, lam_w)   # (22s), f = 0
    v, w = _sat1(a0, lam_v), _sat1(a1, lam_w)                 # u^
    sg = _dphi_v4(x, y, c, s, C * v, S * v, -S * w, C * w)    # sigma = dphi g u^
    m = 1.0
    for k in range(10):
        sigma[k] = sg[k]
        m += sg[k] * sg[k]
    _learn(W, i, sigma, e, m, alpha, F, wdot)
    ups = 0.0
    if stabiliser:
        decay = 2.0 * ((x * C + y * S) * u0 + (s * C - c * S) * u1)
        if decay + margin * 4.0 * (x * x + y * y + c * c + s * s) >= 0.0:
            ups = 1.0
            b0, b1 = 2.0 * (C * x + S * y), 2.0 * (C * s - S * c)   # g^T dK
            # -du_c/da_c = 1/2 sech^2(a_c / (2 lam_c)) per channel (1/2 for lam = inf)
            t0 = 0.0 if lam_v == np.inf else np.tanh(a0 / (2.0 * lam_v))
            t1 = 0.0 if lam_w == np.inf else np.tanh(a1 / (2.0 * lam_w))
            b0 *= 0.5 * (1.0 - t0 * t0)
            b1 *= 0.5 * (1.0 - t1 * t1)
            st = _dphi_v4(x, y, c, s, C * b0, S * b0, -S * b1, C * b1)
            for k in range(10):
                wdot[k] += alpha * st[k]
    return e, m, ups


@nb.njit(cache=True, inline="always")
def rotation_gate(d0, d1, gvx, gvy, eps=ROT_FADE):
    """How much of the roundabout to apply, in [0, 1]: the share of the goal direction (d0, d1) (where the
    critic's own field points, -dphi^T W) that runs into the neighbours (cos phi = d^ . G^, G = dV_ii/dp),
    faded out linearly once the goal lies to the left of them by more than eps (d^ . t^ < -eps, t^ =
    -J G^ the roundabout's direction). A fixed-sense rotation that opposes a goal on the left balances
    the goal's tangential pull in a new, stable standoff; gated, the robot passes on the side of its
    goal and the symmetric standoff (goal straight behind the neighbours) still turns right."""
    nd, ng = np.sqrt(d0 * d0 + d1 * d1), np.sqrt(gvx * gvx + gvy * gvy)
    if nd == 0.0 or ng == 0.0:
        return 1.0 if ng > 0.0 else 0.0
    cphi = (d0 * gvx + d1 * gvy) / (nd * ng)
    if cphi <= 0.0:
        return 0.0
    tau = (d0 * gvy - d1 * gvx) / (nd * ng)               # d^ . (-J G^), -J G = (G_y, -G_x)
    return cphi * min(1.0, max(0.0, 1.0 + tau / eps))


@nb.njit(cache=True, inline="always")
def rotation2(gvx, gvy, lam, k):
    """The gyroscopic term u_rot = -k J dV_ii/dp (J the +90 deg rotation; the same sense for every robot):
    perpendicular to dV_ii/dp, so it adds nothing to dV/dt = sum_i dV_ii/dp_i . u_i. With a bound lam
    its length is 2 k lam tanh(||dV_ii/dp|| / (2 lam)) (the unbounded k ||dV_ii/dp|| as lam -> inf)."""
    if k == 0.0:
        return 0.0, 0.0
    if lam == np.inf:
        return k * gvy, -k * gvx
    n = np.sqrt(gvx * gvx + gvy * gvy)
    if n == 0.0:
        return 0.0, 0.0
    c = 2.0 * k * lam * np.tanh(n / (2.0 * lam)) / n
    return c * gvy, -c * gvx


@nb.njit(cache=True, inline="always")
def _control2_sat(W, i, x, y, gvx, gvy, lam, k, gate=True):
    """The saturated (21) on the disc plus the gyroscopic term (times rotation_gate unless gate is False),
    shortened to stay in the disc:
    u = u_s + t u_rot with the largest t in [0, 1] such that ||u|| <= lam. u_rot is perpendicular to
    dV_ii/dp, so dV_ii/dp . u = dV_ii/dp . u_s whatever t is."""
    a0, a1 = _grad2(W, i, x, y)
    s0, s1 = _sat_radial(a0 + gvx, a1 + gvy, lam)
    r0, r1 = rotation2(gvx, gvy, lam, k)
    if gate:
        q = rotation_gate(-a0, -a1, gvx, gvy)
        r0, r1 = q * r0, q * r1
    rr = r0 * r0 + r1 * r1
    if rr == 0.0:
        return s0, s1
    t = 1.0
    if lam != np.inf:
        sr, ss = s0 * r0 + s1 * r1, s0 * s0 + s1 * s1
        if ss + 2.0 * sr + rr > lam * lam:    # |u_s + t u_rot|^2 = lam^2 at the positive root (||u_s|| < lam)
            t = (-sr + np.sqrt(max(sr * sr - rr * (ss - lam * lam), 0.0))) / rr
    return s0 + t * r0, s1 + t * r1


@nb.njit(cache=True, inline="always")
def _control4_sat(W, i, x, y, c, s, C, S, gvx, gvy, lam_v, lam_w, k, gate=True):
    """The saturated (21) per channel; the roundabout in the turn rate: omega_rot = k sat(h . dV_ii/dp)
    (h = (C, S); turn right when the repulsion's gradient points ahead), added to omega and clipped to
    lam_w. omega does not enter dV/dt = v h . dV_ii/dp, so it costs the barrier nothing."""
    g0, g1, g2, g3 = _grad4(W, i, x, y, c, s)
    g0 += gvx
    g1 += gvy
    v = _sat1(C * g0 + S * g1, lam_v)
    w = _sat1(C * g3 - S * g2, lam_w)
    if k != 0.0:
        gd0, gd1 = g0 - gvx, g1 - gvy                         # the critic's own position gradient
        q = rotation_gate(-gd0, -gd1, gvx, gvy) if gate else 1.0
        w += q * k * _sat1(2.0 * (C * gvx + S * gvy), lam_w)
        if lam_w != np.inf:
            w = min(lam_w, max(-lam_w, w))
    return v, w


@nb.njit(cache=True)
def _robot(n, i, px, py, th, gx_goal, gy_goal, goal_th, heading_fixed, W, gvx, gvy, applied, alpha, F, stabiliser,
           margin, learn, dt, sigma, wdot, sat=False, lam_v=np.inf, lam_w=np.inf, krot=0.0, q=1.0):
    """Algorithm 1, lines 3-4, for robot i: the error z~, (23) on W^_i (Euler step dt when learn), then (21).
    sat: the saturation-aware critic with bounds lam_v (integrator: ||u||; unicycle: |v|) and lam_w (|omega|);
    krot: the gyroscopic term's gain (0: none); q: its state cost weight. Returns u_i = (u0, u1)."""
    x, y, c, s, C, S = _error(n, px, py, th, gx_goal, gy_goal, goal_th, heading_fixed)   # z~ = z - z^d
    lv, lw = (lam_v, lam_w) if sat else (np.inf, np.inf)
    plain = not sat and krot == 0.0
    if n == 2:
        if plain:
            u0, u1 = _control2(W, i, x, y, gvx, gvy) if applied else _control2(W, i, x, y, 0.0, 0.0)  # u^: (21) or (20)
        else:
            u0, u1 = (_control2_sat(W, i, x, y, gvx, gvy, lv, krot) if applied
                      else _control2_sat(W, i, x, y, 0.0, 0.0, lv, 0.0))
        if sat:
            terms_integrator_sat(x, y, W, i, lv, u0, u1, alpha, F, stabiliser, margin, sigma, wdot, q)
        else:
            terms_integrator(x, y, W, i, u0, u1, alpha, F, stabiliser, margin, sigma, wdot)
    else:
        if plain:
            u0, u1 = (_control4(W, i, x, y, c, s, C, S, gvx, gvy) if applied
                      else _control4(W, i, x, y, c, s, C, S, 0.0, 0.0))
        else:
            u0, u1 = (_control4_sat(W, i, x, y, c, s, C, S, gvx, gvy, lv, lw, krot) if applied
                      else _control4_sat(W, i, x, y, c, s, C, S, 0.0, 0.0, lv, lw, 0.0))
        if sat:
            terms_unicycle_sat(x, y, c, s, C, S, W, i, lv, lw, u0, u1, alpha, F, stabiliser, margin, sigma, wdot, q)
        else:
            terms_unicycle(x, y, c, s, C, S, W, i, u0, u1, alpha, F, stabiliser, margin, sigma, wdot)
    if learn:
        for k in range(W.shape[1]):
            W[i, k] += dt * wdot[k]                            # line 3: Euler step of (23)
    if n == 2:                                                 # line 4: (21) with the updated W^
        if plain:
            u0, u1 = _control2(W, i, x, y, gvx, gvy)
        else:
            u0, u1 = _control2_sat(W, i, x, y, gvx, gvy, lv, krot)
    else:
        if plain:
            u0, u1 = _control4(W, i, x, y, c, s, C, S, gvx, gvy)
        else:
            u0, u1 = _control4_sat(W, i, x, y, c, s, C, S, gvx, gvy, lv, lw, krot)
    return u0, u1


@nb.njit(cache=True)
def critic_terms_all(n, z, zt, W, u_switch, alpha, F, stabiliser, margin, use_switch):
    """(e, m, Upsilon, sigma, W_dot) of every row without a learning step (tests, critic.critic_terms).

    z (N, n) states, zt (N, n) errors, W (N, eta); u_switch (N, 2) is judged when use_switch, else the
    goal controller (20)."""
    N, eta = W.shape
    e, m, ups = np.empty(N), np.empty(N), np.empty(N)
    sigma, wdot = np.empty((N, eta)), np.empty((N, eta))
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
    for i in range(N):
        if not active[i]:
            u[i, 0] = u[i, 1] = 0.0
            continue
        u[i, 0], u[i, 1] = _robot(fl[DYN_N], i, p[i, 0], p[i, 1], th[i], goals[i, 0], goals[i, 1], goal_th[i],
                                           fl[HEADING_FIXED], W, gV[i, 0], gV[i, 1], fl[SWITCH_APPLIED] == 1,
                                           prm[ALPHA], prm[F_], fl[STABILISER], prm[MARGIN], fl[LEARN], prm[DT],
                                           sigma, wdot, fl[SATURATE] == 1, prm[VMAX], prm[WMAX], prm[K_ROT], prm[Q_W])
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
