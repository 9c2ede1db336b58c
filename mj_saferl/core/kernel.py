"""The compiled episode kernel (numba): Algorithm 1, MuJoCo stepping and the safety audit in one loop.

This is the only implementation of the controller's arithmetic; ``potential``, ``critic``, ``controller``
and ``audit`` call into it. Robot i's work (lines 2-4 of Algorithm 1) is one call of ``_robot`` on its own
state z_i, its weights W^_i and dV_ii/dp_i from the neighbours j with ||p_i - p_j|| <= R.

Physics is stepped from inside the loop by calling MuJoCo's C function ``mj_step`` through ctypes on
the same mjModel / mjData the Python bindings hold (their ``_address``), and state is read and
commands written through the NumPy views of ``qpos`` / ``ctrl``. MuJoCo contacts are counted by a
``<contact data="found">`` sensor of the generated scene.

The boundary is typed: ``run(k_end, mj_step, P, M, st, C, L)`` takes named groups built keyword-only —
:class:`Params` (the constants, from the Config), :class:`MjViews` (MuJoCo's addresses and buffers, from the
Sim), :class:`RobotState` (per-robot arrays), :class:`Counters` (the mutable int / float counters) and
:class:`Logs` (the decimated log) — never a long positional list.

Neighbours come from a uniform cell grid (cell >= R, counting sort, O(N) per step); up to
``DENSE_MAX`` robots the grid is a single cell, i.e. all pairs.
"""

from __future__ import annotations

import ctypes
import glob
import os
from typing import NamedTuple

import numpy as np
from numba.core import types as _nbtypes
from numba.experimental import structref as _structref

from . import guard_step as _gs
from . import obstacles as _ob
from .jit import by_variant, compiled_only, njit, zeroed

DENSE_MAX = 64

# status codes of run()
RUNNING, FINISHED, VIOLATION, NONFINITE, UNDEFINED = 0, 1, 2, 3, 4
# the model ids the kernel dispatches on (Params.model)
INTEGRATOR, UNICYCLE, GENERIC = 0, 1, 2  # GENERIC: u comes from Python (core.generic)
# integer counters Counters.ints[...]
(K, STEPS, NLOG, CONTACTS, NVIOL, NVSTEPS, STOPPED, BAD_ROBOT, BAD_WHAT, FIRST_I, FIRST_J, FIRST_KIND, AUDITED) = range(
    13
)
# ... and the obstacle audit's (obstacles.audit_obstacles' ost = ints[OBS_NVIOL:OBS_CONTACTS]), robot-obstacle contacts
OBS_NVIOL, OBS_NVSTEPS, OBS_FIRST_I, OBS_FIRST_K, OBS_FIRST_KIND, OBS_CONTACTS = range(13, 19)
# float counters Counters.floats[...] (obstacles.audit_obstacles' ofs = floats[OBS_MIN_DIST:])
TIME, MIN_DIST, MIN_SWEPT, FIRST_T, FIRST_D, BAD_D = range(6)
OBS_MIN_DIST, OBS_MIN_SWEPT, OBS_FIRST_T, OBS_FIRST_D = range(6, 10)
BAD_STATE, BAD_CONTROL, BAD_WEIGHTS, BAD_MUJOCO = 0, 1, 2, 3
EXTRAP_W = 6  # columns of an extrapolation state: (x, y, C, S, cb, sb), see extrapolation_set
ROT_FADE = 0.3  # rotation_side: the unicycle's turn changes sense once the goal lies this far (sine) left of them
ROT_FADE_HELD = 0.05  # rotation_side_held: the same among obstacles (sine), the fade's rest to the heading's side
STEER_HORIZON = 2.0  # s: steer2 predicts closest approaches this far ahead (ORCA's default time horizon)
STEER_MAX = 0.5  # rad: steer2's largest turn of a command in one control step
STEER_SIDE = 0.35  # steer2: a pair predicted to miss by more than this x D turns to widen the miss on its own side
ROT_YIELD = 0.5  # _control2_sat: the roundabout may take at most this share of the saturated control along itself
SLIDE_PASS = 0.2  # unslide2: a pair passes against the roundabout once u_s,i - u_j runs this x vmax the other way
ROT_DRIVE = 0.5  # _control4_sat: the unicycle roundabout's forward speed along the neighbours' right tangent, x vmax
ROT_DRIVE_SLACK = 0.1  # _control4_sat: that drive acts while h . G^ <= this (forward motion no more than ~6 deg into G)
ROT_YIELD_V = 0.5  # _control4_sat: a unicycle turning against the roundabout's sense slows by up to this share of v
ROT_ABEAM = 0.3  # _control4_sat: ... while its neighbours are abeam, |h . G^| <= this (within ~17 deg of the beam)


class Params(NamedTuple):
    """The episode's constants (units: m, s, rad); immutable inside the kernel. Build with :func:`params`."""

    model: int  # INTEGRATOR, UNICYCLE (the written-out per-robot math) or GENERIC (external u)
    has_heading: bool  # the state carries a heading (read from qpos, logged)
    R: float  # detection radius
    r: float  # safety distance
    alpha: float  # learning rate of (23)
    F: float  # F_i of (23)
    stabiliser: bool  # the Section IV stabilising term
    margin: float  # its switch margin c
    switch_applied: bool  # Upsilon judges the applied control (21), else the goal controller (20)
    heading_fixed: bool  # unicycle q^d: the fixed goal heading, else the bearing to the goal
    learn: bool  # Euler step of (23) on W^
    dt: float  # control period
    timestep: float  # physics step
    goal_radius: float  # removes: the goal region's radius
    vmax: float  # speed limit (inf: none)
    wmax: float  # unicycle turn-rate limit (inf: none)
    reach_tol: float  # end_when_reached: distance that counts as at the goal
    removes: bool  # Section IV-B: robots inside their goal region leave the scene
    stop_on_violation: bool  # stop at the first audited violation
    substeps: int  # physics steps per control step
    log_every: int  # control steps per log row
    n_ctrl: int  # control steps of the episode
    external: bool  # u comes from Python: run() does one control step per call (always for GENERIC)
    drive_unicycle: bool  # (v, omega) -> the x/y servos along the heading and the yaw servo
    end_when_reached: bool  # end when every active robot is within reach_tol of its goal
    extrapolation: np.ndarray  # (P, 6) the learning law "extrapolated"'s states (extrapolation_set); (0, 6): "paper"
    alpha_ext: float  # their learning rate, alpha * extrapolation_gain
    extrap_q: int  # how many of them each control step evaluates, in turn
    saturate: bool  # the saturation-aware critic: input cost U(u) with lambda = vmax (, wmax)
    rotation_gain: float  # k of the gyroscopic term (integrator) / the turn-rate roundabout (unicycle); 0: none
    state_weight: float  # the saturation-aware critic's state cost q ||z~||^2
    R_rep: float  # range of the repulsion (10) (R: the paper's; sensing stays within R)
    obstacles: _ob.Packed  # static obstacles and their grid (obstacles.pack; empty: none)
    guard: _gs.GuardParams  # the sampled-data guard applied in the loop after (21) (guard_step.off(): none)


# -- compile-time variants of Params -----------------------------------------------------------
#
# What the kernel compiles is decided by Params' class, one subclass per variant (model, saturate, rotation,
# obstacles, guard): numba types each class separately, so run() and critic_step() get one specialisation per variant,
# and the by_variant functions below (_critic_pairs, _robots, _audit_obstacles, _guard_step) compile only that
# variant's arithmetic (the other model's, the other critic forms', the obstacle and the guard code are pruned
# before typing). The first episode
# of the default configuration compiles one variant instead of everything (docs/performance.md, "Kernel compile
# time"). kernel.params() picks the class; _replace() re-picks it, so a variant field cannot go stale.


def _variant(model: int, saturate: bool, rotation_gain: float, obstacles: _ob.Packed, guard: _gs.GuardParams) -> tuple:
    """(model, saturate, rotation, obstacles, guard) of a Params; GENERIC has no compiled critic and no guard in the
    loop (its u comes from Python), only obstacles count."""
    has_obstacles = len(obstacles.kind) > 0
    if model == GENERIC:
        return (GENERIC, False, False, has_obstacles, False)
    return (int(model), bool(saturate), rotation_gain != 0.0, has_obstacles, bool(guard.on))


def _replace_variant(self, **changes):
    """NamedTuple._replace that re-picks the variant class (a changed model, saturate, rotation gain or obstacles)."""
    P = Params._replace(self, **changes)
    return PARAMS_VARIANTS[_variant(P.model, P.saturate, P.rotation_gain, P.obstacles, P.guard)](*P)


PARAMS_VARIANTS: dict = {}  # variant -> its Params subclass, a module attribute (numba's cache pickles it by name)
for _key in [(GENERIC, False, False, o, False) for o in (False, True)] + [
    (m, s, r, o, g)
    for m in (INTEGRATOR, UNICYCLE)
    for s in (False, True)
    for r in (False, True)
    for o in (False, True)
    for g in (False, True)
]:
    _name = "Params_" + "_".join(
        [("integrator", "unicycle", "generic")[_key[0]]]
        + [w for w, on in zip(("saturate", "rotation", "obstacles", "guard"), _key[1:]) if on]
    )
    PARAMS_VARIANTS[_key] = globals()[_name] = type(
        _name,
        (Params,),
        {"__slots__": (), "__module__": __name__, "__qualname__": _name, "variant": _key, "_replace": _replace_variant},
    )
del _key, _name


def params(
    *,
    model: int = INTEGRATOR,
    has_heading: bool | None = None,
    R: float = np.inf,
    r: float = 0.0,
    alpha: float = 0.0,
    F: float = 0.0,
    stabiliser: bool = False,
    margin: float = 0.0,
    switch_applied: bool = True,
    heading_fixed: bool = False,
    learn: bool = True,
    dt: float = 0.0,
    timestep: float = 0.0,
    goal_radius: float = 0.0,
    vmax: float | None = None,
    wmax: float | None = None,
    reach_tol: float = 0.0,
    removes: bool = False,
    stop_on_violation: bool = False,
    substeps: int = 1,
    log_every: int = 1,
    n_ctrl: int = 0,
    external: bool = False,
    drive_unicycle: bool = False,
    end_when_reached: bool = False,
    extrapolation=None,
    extrapolation_gain: float = 1.0,
    extrapolation_per_step: int | None = None,
    saturate: bool = False,
    rotation_gain: float = 0.0,
    state_weight: float = 1.0,
    obstacles: _ob.Packed | None = None,
    repulsion_radius: float | None = None,
    guard: _gs.GuardParams | None = None,
) -> Params:
    """Params, keyword-only, every field cast to its type (one compiled signature). vmax, wmax None: no limit;
    has_heading None: from the model.

    extrapolation: None for the paper's learning law (23) on the trajectory only, or the (P, 6) states of
    ``extrapolation_set`` at which the law "extrapolated" also evaluates (22), (23) and the stabiliser, with the
    learning rate alpha * extrapolation_gain; extrapolation_per_step (1 .. P, None = P) of them per control step,
    in turn (control step k evaluates states k q .. k q + q - 1 mod P): the average over P / q steps is the
    average over all P at a fraction of the cost. repulsion_radius: the R of (10) (None: R, the paper's); guard:
    SafetyGuard.params, run by the loop after (21) unless external (None: no guard)."""
    ext = np.zeros((0, EXTRAP_W)) if extrapolation is None else np.ascontiguousarray(extrapolation, dtype=float)
    if ext.ndim != 2 or ext.shape[1] != EXTRAP_W:
        raise ValueError(f"extrapolation: got shape {ext.shape}, expected (P, {EXTRAP_W}) from extrapolation_set")
    q = len(ext) if extrapolation_per_step is None else int(extrapolation_per_step)
    if len(ext) and not 1 <= q <= len(ext):
        raise ValueError(f"extrapolation_per_step: got {extrapolation_per_step!r}, expected 1 .. {len(ext)}")
    obstacles = _ob.pack((), r, R) if obstacles is None else obstacles
    guard = _gs.off() if guard is None else guard
    return PARAMS_VARIANTS[_variant(model, saturate, float(rotation_gain), obstacles, guard)](
        model=int(model),
        has_heading=bool(model == UNICYCLE if has_heading is None else has_heading),
        R=float(R),
        r=float(r),
        alpha=float(alpha),
        F=float(F),
        stabiliser=bool(stabiliser),
        margin=float(margin),
        switch_applied=bool(switch_applied),
        heading_fixed=bool(heading_fixed),
        learn=bool(learn),
        dt=float(dt),
        timestep=float(timestep),
        goal_radius=float(goal_radius),
        vmax=np.inf if vmax is None else float(vmax),
        wmax=np.inf if wmax is None else float(wmax),
        reach_tol=float(reach_tol),
        removes=bool(removes),
        stop_on_violation=bool(stop_on_violation),
        substeps=int(substeps),
        log_every=int(log_every),
        n_ctrl=int(n_ctrl),
        external=bool(external or model == GENERIC),  # GENERIC: u always comes from Python
        drive_unicycle=bool(drive_unicycle),
        end_when_reached=bool(end_when_reached),
        extrapolation=ext,
        alpha_ext=float(alpha) * float(extrapolation_gain),
        extrap_q=int(q),
        saturate=bool(saturate),
        rotation_gain=float(rotation_gain),
        state_weight=float(state_weight),
        R_rep=float(R) if repulsion_radius is None else float(repulsion_radius),
        obstacles=obstacles,
        guard=guard,
    )


class MjViews(NamedTuple):
    """MuJoCo as the kernel sees it: the mjModel / mjData addresses for ``mj_step`` and NumPy views of their
    buffers (written in place), with the per-robot index arrays (N,) / (N, n_act). From ``Sim.kernel_arrays()``."""

    m_addr: int
    d_addr: int
    qpos: np.ndarray
    qvel: np.ndarray
    ctrl: np.ndarray
    sensordata: np.ndarray
    contact_adr: int  # the contact sensor's entry in sensordata
    obstacle_contact_adr: int  # the robot-obstacle contact sensor's entry (-1: no obstacles)
    warnings: np.ndarray  # mjData.warning.number
    bad_warnings: np.ndarray  # the instability warnings that stop the episode
    qx: np.ndarray  # qpos address of each robot's x, y, yaw
    qy: np.ndarray
    qth: np.ndarray
    dx: np.ndarray  # qvel address of each robot's x, y velocity (the guard's measured velocities)
    dy: np.ndarray
    act: np.ndarray  # (N, n_act) actuator ids
    hull_geom: np.ndarray  # each robot's colliding geom
    geom_contype: np.ndarray
    geom_conaffinity: np.ndarray


class RobotState(NamedTuple):
    """Per-robot arrays, one row per robot, updated in place: goals (N, 2), goal_th (N,), W (N, eta),
    active (N,) bool, arrival (N,) s (nan: not yet), u (N, 2) commands, p / p_prev (N, 2), th (N,), and the
    potential's gV (N, 2) = dV_ii/dp_i, V (N,)."""

    goals: np.ndarray
    goal_th: np.ndarray
    W: np.ndarray
    active: np.ndarray
    arrival: np.ndarray
    u: np.ndarray
    p: np.ndarray
    th: np.ndarray
    p_prev: np.ndarray
    gV: np.ndarray
    V: np.ndarray


def robot_state(*, goals, W, goal_th=None, active=None, p=None, th=None) -> RobotState:
    """A RobotState for N = len(goals) robots; the arrays not given are allocated (zeros; all active)."""
    goals = np.ascontiguousarray(goals, dtype=float)
    N = len(goals)
    return RobotState(
        goals=goals,
        goal_th=np.zeros(N) if goal_th is None else np.asarray(goal_th, dtype=float),
        W=W,
        active=np.ones(N, dtype=bool) if active is None else active,
        arrival=np.full(N, np.nan),
        u=np.zeros((N, 2)),
        p=np.zeros((N, 2)) if p is None else p,
        th=np.zeros(N) if th is None else th,
        p_prev=np.zeros((N, 2)),
        gV=np.zeros((N, 2)),
        V=np.zeros(N),
    )


class Counters(NamedTuple):
    """Mutable counters: ints[K ... AUDITED] (int64), floats[TIME ... BAD_D]."""

    ints: np.ndarray
    floats: np.ndarray


def counters(t0: float = 0.0) -> Counters:
    """Fresh counters: no violation yet, running minima at inf, time t0."""
    ist, fst = np.zeros(19, np.int64), np.zeros(10)
    ist[FIRST_I] = ist[OBS_FIRST_I] = ist[OBS_FIRST_K] = -1
    fst[TIME], fst[MIN_DIST], fst[MIN_SWEPT], fst[OBS_MIN_DIST], fst[OBS_MIN_SWEPT] = t0, np.inf, np.inf, np.inf, np.inf
    return Counters(ist, fst)


class Logs(NamedTuple):
    """The decimated log, preallocated at S rows: time (S,), positions (S, N, 2), headings (S, N) (or (S, 0)),
    weights (S, N, eta), controls (S, N, 2), min_distance (S,), max_error (S,), errors (S, N), active (S, N)."""

    time: np.ndarray
    positions: np.ndarray
    headings: np.ndarray
    weights: np.ndarray
    controls: np.ndarray
    min_distance: np.ndarray
    max_error: np.ndarray
    errors: np.ndarray
    active: np.ndarray


def mj_step_function():
    """MuJoCo's ``mj_step(const mjModel*, mjData*)`` from the shared library the bindings loaded."""
    import mujoco

    here = os.path.dirname(mujoco.__file__)
    libs = sorted(
        glob.glob(os.path.join(here, "libmujoco.so*"))
        + glob.glob(os.path.join(here, "libmujoco*.dylib"))
        + glob.glob(os.path.join(here, "mujoco.dll"))
    )
    if not libs:
        raise ImportError(f"the MuJoCo shared library was not found next to {mujoco.__file__}")
    fn = ctypes.CDLL(libs[0]).mj_step
    fn.argtypes = [ctypes.c_uint64, ctypes.c_uint64]  # the two pointers, passed as addresses
    fn.restype = None
    return fn


# -- one robot's critic, per model: the quadratic basis (14) written out -----------------------
#
# integrator: z~ = (x, y) = p - p^d, phi = [x^2, xy, y^2], g = I, f = 0.
# unicycle (Section IV-B): z = (x, y, cos th, sin th), z~ = z - z^d = (x, y, c, s), phi = the 10 products
# z~_a z~_b (a <= b, row-major: x^2, xy, xc, xs, y^2, yc, ys, c^2, cs, s^2), f = 0 and
# g(z) = [[C, 0], [S, 0], [0, -S], [0, C]] with C, S = cos th, sin th of the robot's own heading.
# Scalars and small tuples only: these run N times per control step.


@njit(inline="always")
def _grad2(W, i, x, y):
    """dphi(z~)^T W^_i, the gradient of V^ = W^T phi (19)."""
    return 2.0 * W[i, 0] * x + W[i, 1] * y, W[i, 1] * x + 2.0 * W[i, 2] * y


@njit(inline="always")
def _dphi_v2(x, y, v0, v1):
    """dphi(z~) v."""
    return 2.0 * x * v0, x * v1 + y * v0, 2.0 * y * v1


@njit(inline="always")
def _grad4(W, i, x, y, c, s):
    w = W[i]
    return (
        2.0 * w[0] * x + w[1] * y + w[2] * c + w[3] * s,
        w[1] * x + 2.0 * w[4] * y + w[5] * c + w[6] * s,
        w[2] * x + w[5] * y + 2.0 * w[7] * c + w[8] * s,
        w[3] * x + w[6] * y + w[8] * c + 2.0 * w[9] * s,
    )


@njit(inline="always")
def _dphi_v4(x, y, c, s, v0, v1, v2, v3):
    return (
        2.0 * x * v0,
        x * v1 + y * v0,
        x * v2 + c * v0,
        x * v3 + s * v0,
        2.0 * y * v1,
        y * v2 + c * v1,
        y * v3 + s * v1,
        2.0 * c * v2,
        c * v3 + s * v2,
        2.0 * s * v3,
    )


@njit(inline="always")
def _learn(W, i, sig, e, m, alpha, F, wdot):
    """(23): W' = -alpha (sigma / m^2) e - alpha F W;  m = ||sigma||^2 + 1 (given)."""
    c = -alpha * e / (m * m)
    for k in range(len(sig)):
        wdot[k] = c * sig[k] - alpha * F * W[i, k]


@njit(inline="always")
def terms_integrator(x, y, W, i, u0, u1, P, sigma, wdot):
    """Robot i's Bellman residual (22), learning law (23) and Section IV stabiliser; returns (e, m, Upsilon).

    (x, y) = z~; (u0, u1) = u^, the control the switch judges; P: Params. Writes sigma and W_dot (3,)."""
    return state_terms_integrator(x, y, W, i, u0, u1, P.alpha, P.F, P.stabiliser, P.margin, sigma, wdot)


@njit(inline="always")
def state_terms_integrator(x, y, W, i, u0, u1, alpha, F, stabiliser, margin, sigma, wdot):
    """terms_integrator at one state with the rates given as scalars (the trajectory's and the extrapolation's)."""
    gx, gy = _grad2(W, i, x, y)  # dphi^T W  (= g^T dphi^T W, g = I)
    e = x * x + y * y - 0.25 * (gx * gx + gy * gy)  # (22) with f = 0
    sg = _dphi_v2(x, y, -0.5 * gx, -0.5 * gy)  # sigma = dphi (f - 1/2 g g^T dphi^T W)
    m = 1.0 + sg[0] * sg[0] + sg[1] * sg[1] + sg[2] * sg[2]
    sigma[0], sigma[1], sigma[2] = sg
    _learn(W, i, sigma, e, m, alpha, F, wdot)
    ups = 0.0
    if stabiliser:  # K = z~^T z~, dK = 2 z~; Upsilon = 0 iff dK^T (f + g u^) < -c ||dK||^2
        if 2.0 * (x * u0 + y * u1) + margin * 4.0 * (x * x + y * y) >= 0.0:
            ups = 1.0
            st = _dphi_v2(x, y, 2.0 * x, 2.0 * y)  # dphi g g^T dK
            for k in range(3):
                wdot[k] += 0.5 * alpha * st[k]  # + alpha/2 Upsilon dphi g g^T dK
    return e, m, ups


@njit(inline="always")
def terms_unicycle(x, y, c, s, C, S, W, i, u0, u1, P, sigma, wdot):
    """As terms_integrator for the unicycle: z~ = (x, y, c, s), heading cos/sin (C, S); sigma, W_dot (10,)."""
    return state_terms_unicycle(x, y, c, s, C, S, W, i, u0, u1, P.alpha, P.F, P.stabiliser, P.margin, sigma, wdot)


@njit(inline="always")
def state_terms_unicycle(x, y, c, s, C, S, W, i, u0, u1, alpha, F, stabiliser, margin, sigma, wdot):
    """terms_unicycle at one state with the rates given as scalars."""
    g0, g1, g2, g3 = _grad4(W, i, x, y, c, s)  # dphi^T W
    a0, a1 = C * g0 + S * g1, C * g3 - S * g2  # g^T dphi^T W
    e = x * x + y * y + c * c + s * s - 0.25 * (a0 * a0 + a1 * a1)  # (22) with f = 0
    sg = _dphi_v4(x, y, c, s, -0.5 * C * a0, -0.5 * S * a0, 0.5 * S * a1, -0.5 * C * a1)  # -1/2 dphi g g^T dphi^T W
    m = 1.0
    for k in range(10):
        sigma[k] = sg[k]
        m += sg[k] * sg[k]
    _learn(W, i, sigma, e, m, alpha, F, wdot)
    ups = 0.0
    if stabiliser:  # dK = 2 z~; dK^T g u^ = 2 (x C u0 + y S u0 - c S u1 + s C u1)
        decay = 2.0 * ((x * C + y * S) * u0 + (s * C - c * S) * u1)
        if decay + margin * 4.0 * (x * x + y * y + c * c + s * s) >= 0.0:
            ups = 1.0
            b0, b1 = 2.0 * (C * x + S * y), 2.0 * (C * s - S * c)  # g^T dK
            st = _dphi_v4(x, y, c, s, C * b0, S * b0, -S * b1, C * b1)
            for k in range(10):
                wdot[k] += 0.5 * alpha * st[k]
    return e, m, ups


@njit(inline="always")
def _control2(W, i, x, y, gvx, gvy):
    """(21): u = -1/2 g^T (dphi^T W^ + dV_ii/dz~), dV_ii/dp = (gvx, gvy); 0 gives the goal controller (20)."""
    gx, gy = _grad2(W, i, x, y)
    return -0.5 * (gx + gvx), -0.5 * (gy + gvy)


@njit(inline="always")
def _control4(W, i, x, y, c, s, C, S, gvx, gvy):
    g0, g1, g2, g3 = _grad4(W, i, x, y, c, s)
    g0 += gvx  # V_ii depends on the position part only
    g1 += gvy
    return -0.5 * (C * g0 + S * g1), -0.5 * (C * g3 - S * g2)


# -- Bellman-error extrapolation (concurrent learning; Kamalapurkar, Walters & Dixon, Automatica 2016) ----
#
# On a straight path sigma(s v) = s^2 sigma(v): the on-trajectory information int sigma sigma^T / m^2 has rank 1
# and W^ freezes wherever the transient left it. With its own model only (f_i = 0, g_i, its own goal), robot i
# also evaluates the residual (22), the gradient term of (23) and the stabiliser at fixed states z_k around its
# own goal and adds their average. The stabiliser is judged on the goal controller (20) at z_k (no neighbour is
# sensed there). The Bellman term alone has spurious equilibria: at W^ = [a, 0, 0] (integrator) the policy never
# acts in y, so sigma = dphi(-1/2 g g^T dphi^T W^) has no y^2 component and w_2 never moves; the stabiliser
# at the z_k, where (20) fails to decrease K, is what pushes W^ out of them.

EXTRAP_GOLDEN = np.pi * (3.0 - np.sqrt(5.0))  # rad, the unicycle's heading step between extrapolation states


def extrapolation_set(n: int, points: int, radius: float) -> np.ndarray:
    """The (P, 6) extrapolation states of a robot, relative to its own goal: rows (x, y, C, S, cb, sb) with
    (x, y) = p_k - p^d (m), (C, S) = cos, sin of the heading, (cb, sb) the unit vector from p_k to the goal
    (the bearing q^d of heading_mode "bearing").

    integrator (n = 2): (x, y) = radius (cos a_k, sin a_k), a_k = k pi / P (half a circle: phi(-z) = phi(z)).
    unicycle (n = 4): a_k = 2 pi k / P and headings th_k = k * EXTRAP_GOLDEN (the golden angle, so that
    every P gives headings spread over the circle and not aligned with the positions)."""
    if points < 1 or not radius > 0:
        raise ValueError(
            f"extrapolation: got points = {points!r}, radius = {radius!r}, expected points >= 1 and radius > 0"
        )
    k = np.arange(points)
    a = k * np.pi / points if n == 2 else 2 * np.pi * k / points
    th = np.zeros(points) if n == 2 else k * EXTRAP_GOLDEN
    return np.column_stack([radius * np.cos(a), radius * np.sin(a), np.cos(th), np.sin(th), -np.cos(a), -np.sin(a)])


def extrapolation_for(model):
    """``extrapolate(i, W, X, k0, q, cdf, sdf, heading_fixed, alpha, stabiliser, margin, sig_k, w_k, wdot)`` of
    one model (INTEGRATOR or UNICYCLE), a compile-time constant: the other model's branch is not compiled."""

    @njit(inline="always")
    def extrapolate(i, W, X, k0, q, cdf, sdf, heading_fixed, alpha, stabiliser, margin, sig_k, w_k, wdot):
        """wdot += (1/q) sum_k [ -alpha sigma_k e_k / m_k^2 + alpha/2 Upsilon_k dphi_k g_k g_k^T dK_k ]  ((22), (23)
        and the Section IV stabiliser) over the q states k = k0 .. k0 + q - 1 (mod P) of X (P, 6), Upsilon_k judged on
        the goal controller (20) at z_k; alpha: the extrapolation's rate (Params.alpha_ext).

        Reads only robot i's weights W[i] and its own model (the per-state terms functions); (cdf, sdf) is the
        fixed goal heading's cos, sin (heading_fixed). sig_k, w_k: (eta,) scratch. Returns the mean e_k^2."""
        P = X.shape[0]
        inv = 1.0 / q
        e2 = 0.0
        for j in range(q):
            k = (k0 + j) % P
            x, y = X[k, 0], X[k, 1]
            if model == INTEGRATOR:
                u0, u1 = _control2(W, i, x, y, 0.0, 0.0)  # (20) at z_k
                e, _, _ = state_terms_integrator(x, y, W, i, u0, u1, alpha, 0.0, stabiliser, margin, sig_k, w_k)
            else:
                C, S = X[k, 2], X[k, 3]
                cd, sd = (cdf, sdf) if heading_fixed else (X[k, 4], X[k, 5])
                c, s = C - cd, S - sd  # z~_k = z_k - z^d
                u0, u1 = _control4(W, i, x, y, c, s, C, S, 0.0, 0.0)
                e, _, _ = state_terms_unicycle(
                    x, y, c, s, C, S, W, i, u0, u1, alpha, 0.0, stabiliser, margin, sig_k, w_k
                )
            e2 += e * e
            for j2 in range(len(w_k)):
                wdot[j2] += inv * w_k[j2]
        return e2 * inv

    return extrapolate


extrapolate_integrator, extrapolate_unicycle = extrapolation_for(INTEGRATOR), extrapolation_for(UNICYCLE)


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


@njit(inline="always")
def _lncosh(x):
    """ln cosh x without overflow (large |x|) or cancellation (small |x|: log1p(2 sinh^2(x / 2)))."""
    ax = abs(x)
    if ax < 1.0:
        sh = np.sinh(0.5 * ax)
        return np.log1p(2.0 * sh * sh)
    return ax + np.log1p(np.exp(-2.0 * ax)) - np.log(2.0)


@njit(inline="always")
def _sat1(a, lam):
    """One channel of the saturated (21): -lam tanh(a / (2 lam)); -a / 2 for lam = inf."""
    if lam == np.inf:
        return -0.5 * a
    return -lam * np.tanh(a / (2.0 * lam))


@njit(inline="always")
def _hmin1(a, lam):
    """min_u U(u) + a u of one channel: -2 lam^2 ln cosh(a / (2 lam)); -a^2 / 4 for lam = inf."""
    if lam == np.inf:
        return -0.25 * a * a
    return -2.0 * lam * lam * _lncosh(a / (2.0 * lam))


@njit(inline="always")
def _sat_radial(a0, a1, lam):
    """The radial saturated (21) on the disc ||u|| <= lam: -lam tanh(||a|| / (2 lam)) a / ||a||."""
    n = np.sqrt(a0 * a0 + a1 * a1)
    if lam == np.inf:
        return -0.5 * a0, -0.5 * a1
    if n == 0.0:
        return 0.0, 0.0
    c = -lam * np.tanh(n / (2.0 * lam)) / n
    return c * a0, c * a1


@njit(inline="always")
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
    return (
        radial * h0 * h0 + tangential * h1 * h1,
        (radial - tangential) * h0 * h1,
        radial * h1 * h1 + tangential * h0 * h0,
    )


@njit
def terms_integrator_sat(x, y, W, i, lam, u0, u1, alpha, F, stabiliser, margin, sigma, wdot, q=1.0):
    """terms_integrator for the input cost U (radial, ||u|| <= lam) and state cost q ||z~||^2: (22s), (23),
    the stabiliser.

    (x, y) = z~; (u0, u1) = the control the switch judges. Writes sigma, W_dot (3,); returns (e, m, Upsilon)."""
    a0, a1 = _grad2(W, i, x, y)  # a = g^T dphi^T W (g = I)
    e = q * (x * x + y * y) + _hmin1(np.sqrt(a0 * a0 + a1 * a1), lam)  # (22s), f = 0
    s0, s1 = _sat_radial(a0, a1, lam)  # u^ = the saturated goal control
    sg = _dphi_v2(x, y, s0, s1)  # sigma = de/dW = dphi (f + g u^)
    m = 1.0 + sg[0] * sg[0] + sg[1] * sg[1] + sg[2] * sg[2]
    sigma[0], sigma[1], sigma[2] = sg
    _learn(W, i, sigma, e, m, alpha, F, wdot)  # (23)
    ups = 0.0
    if stabiliser:  # as terms_integrator; -d(dK^T g u^)/dW = dphi g M g^T dK
        if 2.0 * (x * u0 + y * u1) + margin * 4.0 * (x * x + y * y) >= 0.0:
            ups = 1.0
            m00, m01, m11 = _sat_radial_jac(a0, a1, lam)
            b0, b1 = 2.0 * x, 2.0 * y  # g^T dK
            st = _dphi_v2(x, y, m00 * b0 + m01 * b1, m01 * b0 + m11 * b1)
            for k in range(3):
                wdot[k] += alpha * st[k]  # lam = inf: M = I/2, the paper's term
    return e, m, ups


@njit
def terms_unicycle_sat(x, y, c, s, C, S, W, i, lam_v, lam_w, u0, u1, alpha, F, stabiliser, margin, sigma, wdot, q=1.0):
    """terms_unicycle for the input cost U per channel (|v| <= lam_v, |omega| <= lam_w) and state cost
    q ||z~||^2; sigma, W_dot (10,)."""
    g0, g1, g2, g3 = _grad4(W, i, x, y, c, s)
    a0, a1 = C * g0 + S * g1, C * g3 - S * g2  # g^T dphi^T W
    e = q * (x * x + y * y + c * c + s * s) + _hmin1(a0, lam_v) + _hmin1(a1, lam_w)  # (22s), f = 0
    v, w = _sat1(a0, lam_v), _sat1(a1, lam_w)  # u^
    sg = _dphi_v4(x, y, c, s, C * v, S * v, -S * w, C * w)  # sigma = dphi g u^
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
            b0, b1 = 2.0 * (C * x + S * y), 2.0 * (C * s - S * c)  # g^T dK
            # -du_c/da_c = 1/2 sech^2(a_c / (2 lam_c)) per channel (1/2 for lam = inf)
            t0 = 0.0 if lam_v == np.inf else np.tanh(a0 / (2.0 * lam_v))
            t1 = 0.0 if lam_w == np.inf else np.tanh(a1 / (2.0 * lam_w))
            b0 *= 0.5 * (1.0 - t0 * t0)
            b1 *= 0.5 * (1.0 - t1 * t1)
            st = _dphi_v4(x, y, c, s, C * b0, S * b0, -S * b1, C * b1)
            for k in range(10):
                wdot[k] += alpha * st[k]
    return e, m, ups


@njit(inline="always")
def _rotation_share(d0, d1, gvx, gvy, eps, low):
    """cos phi = d^ . G^ (0 if the goal direction (d0, d1) does not run into the neighbours' G = (gvx, gvy))
    times clip(1 + tau / eps, low, 1), tau = d^ . (-J G^): rotation_gate (low = 1: cos phi alone) and
    rotation_side (low = -1)."""
    nd, ng = np.sqrt(d0 * d0 + d1 * d1), np.sqrt(gvx * gvx + gvy * gvy)
    if nd == 0.0 or ng == 0.0:
        return 1.0 if ng > 0.0 else 0.0
    cphi = (d0 * gvx + d1 * gvy) / (nd * ng)
    if cphi <= 0.0:
        return 0.0
    tau = (d0 * gvy - d1 * gvx) / (nd * ng)  # d^ . (-J G^), -J G = (G_y, -G_x)
    return cphi * min(1.0, max(low, 1.0 + tau / eps))


@njit(inline="always")
def rotation_gate(d0, d1, gvx, gvy):
    """How much of the integrator's roundabout to apply, in [0, 1]: the share of the goal direction (d0, d1)
    (where the critic's own field points, -dphi^T W) that runs into the neighbours, cos phi = d^ . G^ with
    G = dV_ii/dp (0 if the goal is away from them). Round 2 also faded it to 0 once the goal lay left of the
    neighbours; that let mirror-image pairs slide side by side along the bisector of their paths (neither
    yields), so the fade is replaced by _control2_sat's yield bound ROT_YIELD (docs/saturation.md)."""
    return _rotation_share(d0, d1, gvx, gvy, ROT_FADE, 1.0)


@njit(inline="always")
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


@njit(inline="always")
def _control2_sat(W, i, x, y, gvx, gvy, lam, k, gate=True):
    """The saturated (21) on the disc plus the gyroscopic term (times rotation_gate unless gate is False),
    shortened to stay in the disc:
    u = u_s + t u_rot with the largest t in [0, 1] such that ||u|| <= lam and (gated) the roundabout yields
    but never stops the robot: u_s . u >= (1 - ROT_YIELD) ||u_s||^2 (a fixed-sense term that cancels u_s is
    a stable standoff). u_rot is perpendicular to dV_ii/dp, so dV_ii/dp . u = dV_ii/dp . u_s whatever t is."""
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
    sr, ss = s0 * r0 + s1 * r1, s0 * s0 + s1 * s1
    if lam != np.inf and ss + 2.0 * sr + rr > lam * lam:
        # |u_s + t u_rot|^2 = lam^2 at the positive root (||u_s|| < lam)
        t = (-sr + np.sqrt(max(sr * sr - rr * (ss - lam * lam), 0.0))) / rr
    if gate and sr < 0.0:  # yield, never stop: u_s . u >= (1 - ROT_YIELD) ||u_s||^2
        t = min(t, ROT_YIELD * ss / -sr)
    return s0 + t * r0, s1 + t * r1


@njit
def unslide2(p, active, pi, pj, pd, cnt, D, gV, W, z6, lam, u):
    """critic-sat's end of the slide (integrator, no obstacles; before steer2): a robot i on which (10) acts
    (gV_i != 0) drops its roundabout, u_i = u_s,i (the saturated (21), _sat_radial), when with it dropped it
    would already go round every neighbour j within D = R_rep against the roundabout's sense: the relative
    velocity u_s,i - u_j (u_j the neighbour's command of this step) runs at least SLIDE_PASS x lam along
    +J n_ij (n_ij the unit vector from i to j; the roundabout, -k J dV_ii/dp, runs along -J n_ij). Measured
    reason (docs/saturation.md, round 6): a robot whose goal crosses behind a neighbour that drives away at full
    speed (the neighbour's goal away from it, so rotation_gate gives the neighbour no roundabout) was carried
    round in front of it by its own roundabout, which exactly cancelled the tangential u_s,i - u_j: the two ran
    side by side at 0.16-0.18 m for 3-6 s (N = 50 paper seed 100, robots 20 / 15 and 41 / 36), the one off its
    course by ~30 deg. The roundabout is perpendicular to dV_ii/dp_i, so dV_ii/dp_i . u_i and the derivative of
    the total potential (10) are those of the saturated (21) with or without it. The decisions read the commands
    as they came (u before any change); W, z6 (N, 6): the updated W^ and z~ of _robots' line 4, so u_s,i is the
    very u_s of _control2_sat. u (N, 2) is changed in place."""
    N = u.shape[0]
    us = zeroed(np.empty((N, 2)))
    state = zeroed(np.empty(N, np.int8))  # 0: no neighbour within D seen, 1: every one passed the other way, -1: else
    rear = zeroed(np.empty(N, np.int8))  # 1: in convoy behind a neighbour within D (u_s,i - u_j below SLIDE_PASS lam)
    for i in range(N):
        if active[i] and (gV[i, 0] != 0.0 or gV[i, 1] != 0.0):
            a0, a1 = _grad2(W, i, z6[i, 0], z6[i, 1])
            us[i, 0], us[i, 1] = _sat_radial(a0 + gV[i, 0], a1 + gV[i, 1], lam)
    for k in range(cnt):
        i, j = pi[k], pj[k]
        if pd[k] >= D or not (active[i] and active[j]):
            continue
        nx, ny = (p[j, 0] - p[i, 0]) / pd[k], (p[j, 1] - p[i, 1]) / pd[k]
        for a, b, s in ((i, j, 1.0), (j, i, -1.0)):
            if state[a] < 0 or (gV[a, 0] == 0.0 and gV[a, 1] == 0.0):
                continue
            # (u_s,a - u_b) . (+J n_ab), +J n = (-n_y, n_x), n_ab = s n
            w = s * (-(us[a, 0] - u[b, 0]) * ny + (us[a, 1] - u[b, 1]) * nx)
            state[a] = 1 if w >= SLIDE_PASS * lam else -1
            rx, ry = us[a, 0] - u[b, 0], us[a, 1] - u[b, 1]
            if (
                rx * rx + ry * ry < (SLIDE_PASS * lam) ** 2
                and s * (nx * u[b, 0] + ny * u[b, 1]) > 0.0
                and s * (nx * us[a, 0] + ny * us[a, 1]) > 0.0
            ):
                rear[a] = 1
    for i in range(N):
        if state[i] > 0:
            u[i, 0], u[i, 1] = us[i, 0], us[i, 1]
        elif rear[i] > 0:  # fall back: the unit perpendicular to G pointing against u_s, at most ROT_YIELD, in the disc
            gx, gy = gV[i, 0], gV[i, 1]
            ng = np.sqrt(gx * gx + gy * gy)
            tx, ty = -gy / ng, gx / ng  # J G^
            c = -(us[i, 0] * tx + us[i, 1] * ty)
            if c < 0.0:
                tx, ty, c = -tx, -ty, -c
            if c == 0.0:
                continue
            ss = us[i, 0] * us[i, 0] + us[i, 1] * us[i, 1]
            t = min(ROT_YIELD * ss / c, c + np.sqrt(max(c * c + lam * lam - ss, 0.0)))
            u[i, 0], u[i, 1] = us[i, 0] + t * tx, us[i, 1] + t * ty


@njit
def steer2(p, active, pi, pj, pd, cnt, R, D, gV, u):
    """critic-sat's anticipation (integrator, no obstacles): each robot on which no repulsion acts (gV_i = 0: no
    neighbour within R_rep) and whose closest approach to a sensed neighbour j (within R), predicted from the two
    commands u (N, 2) of this step held for at most STEER_HORIZON s, is below D turns u_i at unchanged speed, by
    beta_i = sum_j s_ij (D - miss_ij) / (2 ||u_i|| t_ij) (each of the two takes half of the missing lateral offset
    over the time t_ij to the closest approach; positive = clockwise), at most STEER_MAX either way. On a course
    near dead centre (miss_ij <= STEER_SIDE D) s_ij = 1: clockwise, the roundabout's sense (both robots of a
    pair turn right, which makes a swap a roundabout); a pair that already misses on one side keeps it,
    s_ij = the share of a clockwise turn of u_i along the direction away from j's closest-approach point
    (in [-1, 1]; round 6: clockwise for every pair made robots that pass right-side-to-right-side cross over in
    front of each other into (10)'s range, docs/saturation.md). Only robots with gV_i = 0 change, so
    sum_i dV_ii/dp_i . u_i, the derivative of the total potential (10), is exactly that of the saturated (21)
    with the roundabout. pi, pj, pd, cnt: the sensed candidate pairs (critic_step's); u is changed in place."""
    N = u.shape[0]
    beta = zeroed(np.empty(N))
    for k in range(cnt):
        i, j = pi[k], pj[k]
        if pd[k] > R or not (active[i] and active[j]):
            continue
        dx, dy = p[j, 0] - p[i, 0], p[j, 1] - p[i, 1]
        vx, vy = u[j, 0] - u[i, 0], u[j, 1] - u[i, 1]
        vv = vx * vx + vy * vy
        if vv == 0.0:
            continue
        tc = -(dx * vx + dy * vy) / vv
        if tc <= 0.0 or tc > STEER_HORIZON:
            continue
        mx, my = dx + tc * vx, dy + tc * vy
        miss = np.sqrt(mx * mx + my * my)
        if miss >= D:
            continue
        side = miss > STEER_SIDE * D  # the pair misses on a side: widen it there
        for a, sg in ((i, -1.0), (j, 1.0)):
            sp = np.sqrt(u[a, 0] * u[a, 0] + u[a, 1] * u[a, 1])
            if sp == 0.0:
                continue
            share = 1.0  # clockwise (the roundabout's sense), the whole turn
            if side:  # the share of a clockwise turn that moves a away from the other, along sg m^ (signed)
                share = (u[a, 1] * sg * mx - u[a, 0] * sg * my) / (sp * miss)
            beta[a] += share * (D - miss) / (2.0 * sp * tc)
    for i in range(N):
        if beta[i] == 0.0 or gV[i, 0] != 0.0 or gV[i, 1] != 0.0:
            continue
        b = min(STEER_MAX, max(-STEER_MAX, beta[i]))
        c, sn = np.cos(b), np.sin(b)
        u[i, 0], u[i, 1] = c * u[i, 0] + sn * u[i, 1], -sn * u[i, 0] + c * u[i, 1]


@njit
def obstacle_sense2(W, p, active, gV, z6, R, kind, geo, safe, origin, h, gx, gy, start, items, lam, k, u):
    """The integrator's roundabout at obstacles: where the sensed obstacles' part G_o of G = dV_ii/dp dominates
    (|G_o| >= |G - G_o|) and the common sense of the gyroscopic term, -k J G, points away from the side of the
    critic's goal direction d = -dphi^T W (d . (-J G) < 0), u[i] becomes _control2_sat with the sense reversed
    (+k J G): around a wall's end or a block's corner each robot slides toward its own goal's side. Measured
    reason (doorway and corridor seeds 100-109, R_rep = 0.2 m): with one sense for all, the robots that pass a
    gap's lower end (or the corridor's upper-left and lower-right wall ends) were pushed back around it, 8 or 9
    of 10 home in each of the 20 episodes (doorway 100, corridor 100 and 101 looked at). Either sense is
    perpendicular to G, so dV/dt = G . u is that of the saturated (21) as before (the robot's obstacle terms
    are its own, and its pair terms are outweighed here); robot-robot meetings away from obstacles keep the
    common sense. z6 (N, 6): z~ of each robot (_robots' scratch); it acts
    after (22)-(23), so the judged control stays (21) with the common sense."""
    R2 = R * R
    for i in range(p.shape[0]):
        if not active[i]:
            continue
        gox, goy = 0.0, 0.0
        a_, b_ = _ob.cell_range(p[i, 0], p[i, 1], origin, h, gx, gy, start)
        for t in range(a_, b_):
            m = items[t]
            d, nx, ny = _ob._sd_at(kind, geo, m, p[i, 0], p[i, 1])
            if d > R or d <= safe[m]:
                continue
            coef = _ob._term(d, safe[m], R2)[1]
            gox += coef * nx
            goy += coef * ny
        if gox == 0.0 and goy == 0.0:
            continue
        gvx, gvy = gV[i, 0], gV[i, 1]
        if gox * gox + goy * goy < (gvx - gox) ** 2 + (gvy - goy) ** 2:
            continue  # the neighbours dominate: the common sense (the roundabout between robots)
        x, y = z6[i, 0], z6[i, 1]
        a0, a1 = _grad2(W, i, x, y)
        if -a0 * gvy + a1 * gvx >= 0.0:  # d . (G_y, -G_x) with d = -(a0, a1): the common sense is the goal's side
            continue
        u[i, 0], u[i, 1] = _control2_sat(W, i, x, y, gvx, gvy, lam, -k)


@njit(inline="always")
def rotation_side(d0, d1, gvx, gvy, eps=ROT_FADE):
    """The unicycle's signed roundabout share, in [-1, 1]: cos phi (as rotation_gate) times the turn's sense,
    clip(1 + tau / eps, -1, 1): +1 (turn right, the common sense) unless the goal direction (d0, d1) lies to
    the left of the neighbours by more than eps (tau < -eps), then turning left, to the goal's side. A unicycle
    facing its goal with a neighbour ahead has no tangential goal pull to slide past it (the integrator has), so
    fading the turn to 0 there (round 2's integrator gate) leaves a standoff (measured: dense-random seed 103)."""
    return _rotation_share(d0, d1, gvx, gvy, eps, -1.0)


@njit(inline="always")
def rotation_side_held(d0, d1, gvx, gvy, C, S, eps=ROT_FADE_HELD, eps_h=ROT_FADE):
    """rotation_side among obstacles: its sense m = clip(1 + tau / eps, -1, 1) faded over a sine of eps =
    ROT_FADE_HELD instead of ROT_FADE, and where it fades (|m| < 1) the rest of the share, 1 - |m|, goes to the side
    the heading h = (C, S) already passes the neighbours on, clip(h x G^ / eps_h, -1, 1): +1 (turn right) with G
    left of h, -1 (turn left) with G right of it. With rotation_side the fade's zero, m = 0, is a standoff: two
    robots head-on, each heading along its goal, which lies left of the other robot by a sine of ROT_FADE (the
    keep-left arrangement), turn toward their goals, the turn of (21), against a share ~0 of the roundabout, with
    v = 0 (warehouse seed 91: robots 2 and 5 0.3 m apart in the aisle, u ~ 0 from t ~ 3.3 s to the cap), and
    anywhere the share is below ~1/2 the roundabout's turn (at most k lam_w |share|) can be held by (21)'s (at most
    lam_w). Held, the zero lies where the goal is ~0.6 eps left of the neighbours with the heading along it, and
    there the share grows as the heading turns off them: the heading keeps the side it has. Same value for both
    robots of a pair that is the other's half-turn image, as rotation_side."""
    nd, ng = np.sqrt(d0 * d0 + d1 * d1), np.sqrt(gvx * gvx + gvy * gvy)
    if nd == 0.0 or ng == 0.0:
        return 1.0 if ng > 0.0 else 0.0
    cphi = (d0 * gvx + d1 * gvy) / (nd * ng)
    if cphi <= 0.0:
        return 0.0
    m = min(1.0, max(-1.0, 1.0 + (d0 * gvy - d1 * gvx) / (nd * ng) / eps))  # rotation_side's sense, sharper
    side = min(1.0, max(-1.0, (C * gvy - S * gvx) / (ng * eps_h)))  # h x G^: > 0 with G left of h
    return cphi * (m + (1.0 - abs(m)) * side)


@njit(inline="always")
def _control4_sat(W, i, x, y, c, s, C, S, gvx, gvy, lam_v, lam_w, k, gate=True, free=True):
    """The saturated (21) per channel; the roundabout in the turn rate: omega_rot = k side sat(h . dV_ii/dp)
    (h = (C, S); turn right when the repulsion's gradient points ahead, left when the goal lies left of the
    neighbours: side = rotation_side; free False, in scenes with obstacles (_control_for): rotation_side_held),
    added to omega and clipped to lam_w. omega does not enter dV/dt = v h . dV_ii/dp, so it costs the barrier
    nothing at the instant it acts. Gated, v also gets the drive (side > 0, ROT_DRIVE) and, if free, the yield
    (side < 0 with the neighbours abeam, ROT_YIELD_V); both are bounded in docs/saturation.md."""
    g0, g1, g2, g3 = _grad4(W, i, x, y, c, s)
    g0 += gvx
    g1 += gvy
    v = _sat1(C * g0 + S * g1, lam_v)
    w = _sat1(C * g3 - S * g2, lam_w)
    if k != 0.0:
        gd0, gd1 = g0 - gvx, g1 - gvy  # the critic's own position gradient
        if not gate:
            q = 1.0
        elif free:
            q = rotation_side(-gd0, -gd1, gvx, gvy)
        else:  # among obstacles (docs/obstacles.md, round 6)
            q = rotation_side_held(-gd0, -gd1, gvx, gvy, C, S)
        hG = C * gvx + S * gvy
        w += q * k * _sat1(2.0 * hG, lam_w)
        if lam_w != np.inf:
            w = min(lam_w, max(-lam_w, w))
        ng = np.sqrt(gvx * gvx + gvy * gvy)
        if gate and q > 0.0 and ng > 0.0 and lam_v != np.inf and hG <= ROT_DRIVE_SLACK * ng:
            # the roundabout's drive: (21) alone leaves a robot whose goal lies behind its neighbours with v = 0
            # once the turn has put its heading across G (the goal's pull and (10) balance along the line);
            # forward along the right tangent -J G^ = (G_y, -G_x) / |G| it goes round them (dV/dt = v h . G
            # <= ROT_DRIVE_SLACK |G| v: at most ~6 deg into the neighbours; the guard filters v)
            tang = (C * gvy - S * gvx) / ng
            if tang > 0.0:
                v = min(lam_v, v + q * ROT_DRIVE * lam_v * tang)
        if free and gate and q < 0.0 and v > 0.0 and lam_v != np.inf and abs(hG) <= ROT_ABEAM * ng:
            # the yield: two robots side by side, each with its goal beyond the other (mirror images), are held
            # abeam by their turns (the one of q > 0 keeps the other on its left, the reversed one, q < 0, on its
            # right) and slide along together; the reversed one slows, the other gets ahead and turns off in front
            # (dV/dt = v h . G: a smaller v moves it toward 0, whatever the sign of h . G)
            v *= 1.0 + ROT_YIELD_V * q
    return v, w


def _control_for(model, plain, obstacles=False):
    """``control(W, i, x, y, c, s, C, S, gvx, gvy, lam_v, lam_w, krot)`` of one model and form (compile-time
    constants: the other forms are not compiled). The unicycle's is compiled once per variant and called
    (jit.compiled_only), not inlined: _robots calls it twice, and an inline="always" body (_control4_sat with _grad4
    and the roundabout) is copied, typed and lowered at every call site. The integrator's is small and inlined: called,
    it made the critic-sat loop at N = 1000 ~6 % slower (docs/performance.md "Kernel compile time")."""

    @(compiled_only if model == UNICYCLE else njit(inline="always"))
    def control(W, i, x, y, c, s, C, S, gvx, gvy, lam_v, lam_w, krot):
        """(21) of one robot at z~ = (x, y, c, s), heading (C, S), dV_ii/dp = (gvx, gvy); plain: the paper's form,
        else the saturated one with the roundabout gain krot (0 and gvx = gvy = 0: the goal controller (20))."""
        if model == INTEGRATOR:
            if plain:
                return _control2(W, i, x, y, gvx, gvy)
            return _control2_sat(W, i, x, y, gvx, gvy, lam_v, krot)
        if plain:
            return _control4(W, i, x, y, c, s, C, S, gvx, gvy)
        return _control4_sat(W, i, x, y, c, s, C, S, gvx, gvy, lam_v, lam_w, krot, True, not obstacles)

    return control


def _robots_variant(variant):
    """_robots' implementation for a Params variant: model, sat = P.model, P.saturate and plain = (21) in the
    paper's form (neither sat nor a rotation gain) are compile-time constants, the other branches not compiled."""
    model, sat, rot, obstacles, _ = variant
    plain = not sat and not rot
    control = _control_for(model, plain, obstacles)
    extrapolate = extrapolation_for(model)

    def robots(P, st, k0, wd, z6, cs):
        has_h, hfix = P.has_heading, P.heading_fixed
        applied, learn, dt = P.switch_applied, P.learn, P.dt
        alpha, F, stab, margin = P.alpha, P.F, P.stabiliser, P.margin
        krot, q = P.rotation_gain, P.state_weight
        lv, lw = (P.vmax, P.wmax) if sat else (np.inf, np.inf)
        krot_hat = krot if applied else 0.0  # the judged control: (21) itself, or the goal controller (20)
        W, gV, p, goals, goal_th, active, u = st.W, st.gV, st.p, st.goals, st.goal_th, st.active, st.u
        N, eta = W.shape
        sigma = np.empty(eta)
        for i in range(N):  # (22)-(23) at the robot's own state
            if not active[i]:
                continue
            gx, gy = goals[i, 0], goals[i, 1]
            x, y, c, s, C, S = _error_cs(has_h, hfix, p[i, 0], p[i, 1], cs[i, 0], cs[i, 1], gx, gy, goal_th[i])
            z6[i, 0], z6[i, 1], z6[i, 2], z6[i, 3], z6[i, 4], z6[i, 5] = x, y, c, s, C, S  # z~ = z - z^d
            gvx, gvy = (gV[i, 0], gV[i, 1]) if applied else (0.0, 0.0)
            u0, u1 = control(W, i, x, y, c, s, C, S, gvx, gvy, lv, lw, krot_hat)  # u^: (21) or (20)
            wdi = wd[i]
            if model == INTEGRATOR:
                if sat:
                    terms_integrator_sat(x, y, W, i, lv, u0, u1, alpha, F, stab, margin, sigma, wdi, q)
                else:
                    state_terms_integrator(x, y, W, i, u0, u1, alpha, F, stab, margin, sigma, wdi)
            elif sat:
                terms_unicycle_sat(x, y, c, s, C, S, W, i, lv, lw, u0, u1, alpha, F, stab, margin, sigma, wdi, q)
            else:
                state_terms_unicycle(x, y, c, s, C, S, W, i, u0, u1, alpha, F, stab, margin, sigma, wdi)
        X = P.extrapolation
        if X.shape[0] > 0:  # (22)-(23) at the extrapolation states
            hf = hfix and model != INTEGRATOR
            sig_k, w_k = np.empty(eta), np.empty(eta)
            for i in range(N):
                if active[i]:
                    cdf, sdf = (np.cos(goal_th[i]), np.sin(goal_th[i])) if hf else (1.0, 0.0)
                    extrapolate(i, W, X, k0, P.extrap_q, cdf, sdf, hf, P.alpha_ext, stab, margin, sig_k, w_k, wd[i])
        for i in range(N):
            if not active[i]:
                u[i, 0] = u[i, 1] = 0.0
                continue
            if learn:
                for k in range(eta):
                    W[i, k] += dt * wd[i, k]  # line 3: Euler step of (23)
            u[i, 0], u[i, 1] = control(
                W,
                i,
                z6[i, 0],
                z6[i, 1],
                z6[i, 2],
                z6[i, 3],
                z6[i, 4],
                z6[i, 5],
                gV[i, 0],
                gV[i, 1],
                lv,
                lw,
                krot,
            )  # line 4: (21) with the updated W^

    return robots


@by_variant(_robots_variant)
def _robots(P, st, k0, wd, z6, cs):
    """Algorithm 1, lines 3-4, for every active robot of RobotState st (st.gV = dV_ii/dp_i already computed):
    the error z~, (22)-(23) on W^_i (Euler step dt when learn), then (21). With P.extrapolation, (23) also
    averages over P.extrap_q of its states from k0 on (``extrapolate``). Inactive rows get u = 0 and keep W.
    P.saturate: the saturation-aware critic (lambda = P.vmax, P.wmax; state cost P.state_weight);
    P.rotation_gain: the gyroscopic term / turn-rate roundabout (0: none). cs (N, 2): cos, sin of st.th (has_heading).
    wd (N, eta), z6 (N, 6): scratch. Compiled code only: numba compiles P's variant of it (_robots_variant).

    Three passes over the robots with every constant read from P and st once, before them: the per-robot
    arithmetic sees scalars and plain arrays only (no tuple of arrays inside the loop; measured ~5x faster at
    N = 1000 than one pass taking P and st per robot, docs/performance.md)."""
    raise TypeError("kernel._robots runs in compiled code only; from Python call kernel.critic_step")


@njit
def critic_terms_all(P, z, zt, W, u_switch, use_switch, goal_th):
    """(e, m, Upsilon, sigma, W_dot) of every row without a learning step (tests, critic.critic_terms).

    P: Params (model, alpha, F, stabiliser, margin, and the extrapolation: all P.extrapolation states are
    averaged, whatever P.extrap_q); z (N, n) states, zt (N, n) errors, W (N, eta); u_switch (N, 2) is judged
    when use_switch, else the goal controller (20); goal_th (N,) rad: the fixed goal headings (P.heading_fixed)."""
    N, eta = W.shape
    e, m, ups = np.empty(N), np.empty(N), np.empty(N)
    sigma, wdot = np.empty((N, eta)), np.empty((N, eta))
    sig_k, w_k = np.empty(eta), np.empty(eta)
    n_ext = P.extrapolation.shape[0]
    for i in range(N):
        if P.model == INTEGRATOR:
            x, y = zt[i, 0], zt[i, 1]
            u0, u1 = (u_switch[i, 0], u_switch[i, 1]) if use_switch else _control2(W, i, x, y, 0.0, 0.0)
            e[i], m[i], ups[i] = terms_integrator(x, y, W, i, u0, u1, P, sigma[i], wdot[i])
        else:
            x, y, c, s, C, S = zt[i, 0], zt[i, 1], zt[i, 2], zt[i, 3], z[i, 2], z[i, 3]
            u0, u1 = (u_switch[i, 0], u_switch[i, 1]) if use_switch else _control4(W, i, x, y, c, s, C, S, 0.0, 0.0)
            e[i], m[i], ups[i] = terms_unicycle(x, y, c, s, C, S, W, i, u0, u1, P, sigma[i], wdot[i])
        if n_ext > 0:
            hf = P.heading_fixed and P.model != INTEGRATOR
            cdf, sdf = (np.cos(goal_th[i]), np.sin(goal_th[i])) if hf else (1.0, 0.0)
            X, a_ext, stab, margin = P.extrapolation, P.alpha_ext, P.stabiliser, P.margin
            if P.model == INTEGRATOR:
                extrapolate_integrator(i, W, X, 0, n_ext, cdf, sdf, hf, a_ext, stab, margin, sig_k, w_k, wdot[i])
            else:
                extrapolate_unicycle(i, W, X, 0, n_ext, cdf, sdf, hf, a_ext, stab, margin, sig_k, w_k, wdot[i])
    return e, m, ups, sigma, wdot


# -- neighbours ----------------------------------------------------------------------------


@njit
def workspace(N):
    """Scratch arrays for pairs_within: (robot index, pair i, pair j, pair distance), sized so that
    they never grow for dense N and rarely for the grid."""
    cap = N * (N - 1) // 2 if N <= DENSE_MAX else 16 * N
    cap = max(cap, 16)
    return np.empty(N, np.int64), np.empty(cap, np.int64), np.empty(cap, np.int64), np.empty(cap)


@njit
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
    start = zeroed(np.empty(gx * gy + 1, np.int64))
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
    if cnt > len(pi):  # full: the arrays never change inside the scan (cheaper loop), so grow and scan again
        pi, pj, pd = np.empty(2 * cnt, np.int64), np.empty(2 * cnt, np.int64), np.empty(2 * cnt)
        cnt = _grid_scan(ps, order, start, gx, gy, r2, pi, pj, pd)
    return (idx, pi, pj, pd), cnt


@njit(inline="always")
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


@compiled_only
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


@njit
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
        s = min(0.0, (d2 - R * R) / (d2 - r * r))  # (10), before squaring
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


@njit(inline="always")
def _error_s(has_heading, heading_fixed, px, py, th, gx, gy, goal_th):
    """z~ = z - z^d of one robot as (x, y, c, s) (c = s = 0 for the integrator) and its heading's (C, S).
    Unicycle q^d: the bearing from p to the goal, or the fixed goal heading."""
    C, S = (np.cos(th), np.sin(th)) if has_heading else (1.0, 0.0)
    return _error_cs(has_heading, heading_fixed, px, py, C, S, gx, gy, goal_th)


@njit(inline="always")
def _error_cs(has_heading, heading_fixed, px, py, C, S, gx, gy, goal_th):
    """_error_s with the heading given as its (C, S) = (cos th, sin th) (the loop's _read computes them once
    per physics step for the critic, the log and the actuator write)."""
    if not has_heading:
        return px - gx, py - gy, 0.0, 0.0, 1.0, 0.0
    if heading_fixed:
        cd, sd = np.cos(goal_th), np.sin(goal_th)
    else:  # the unit vector to the goal (= cos, sin of its bearing; (1, 0) at the goal, as atan2(0, 0) = 0)
        dx, dy = gx - px, gy - py
        d = np.sqrt(dx * dx + dy * dy)
        cd, sd = (dx / d, dy / d) if d > 0.0 else (1.0, 0.0)
    return px - gx, py - gy, C - cd, S - sd, C, S


@njit
def critic_step(P, st, C, ws):
    """Algorithm 1 for every active robot of RobotState st: sense neighbours inside R (line 2), update W^_i by
    (23) (line 3), compute (21) (line 4). Inactive rows get u = 0 and keep W. Returns a status code
    (UNDEFINED if a sensed pair is within r, with the pair in C.ints[FIRST_I/J], its distance in
    C.floats[BAD_D]). ws: a workspace(N)."""
    (_, pi, pj, pd), cnt = pairs_within(st.p, st.active, P.R, st.p.shape[0] <= DENSE_MAX, ws)
    cs = np.empty((st.p.shape[0], 2))
    if P.has_heading:
        for i in range(st.p.shape[0]):
            cs[i, 0], cs[i, 1] = np.cos(st.th[i]), np.sin(st.th[i])
    return _critic_pairs(P, st, C, pi, pj, pd, cnt, cs, np.empty(st.W.shape), np.empty((st.p.shape[0], 6)))


def _critic_pairs_variant(variant):
    """_critic_pairs' implementation for a Params variant: _critic_of with its values as compile-time constants."""
    model, sat, rot, obstacles, _ = variant
    if model == GENERIC:  # a generic robot type's critic runs in Python (core.generic): nothing compiled here

        def generic(P, st, C, pi, pj, pd, cnt, cs, wd, z6):
            st.u[:] = np.nan  # should a caller run it anyway: the loop's finite check reports NONFINITE
            return RUNNING

        return generic

    def impl(P, st, C, pi, pj, pd, cnt, cs, wd, z6):
        return _critic_of(model, sat, rot, obstacles, P, st, C, pi, pj, pd, cnt, cs, wd, z6)

    return impl


@by_variant(_critic_pairs_variant)
def _critic_pairs(P, st, C, pi, pj, pd, cnt, cs, wd, z6):
    """critic_step on given candidate pairs (a superset of the active pairs within R); cs (N, 2): cos, sin of
    st.th; wd (N, eta), z6 (N, 6): scratch (the loop allocates them once per episode). Compiled code only (numba
    compiles P's variant of it, _critic_of); from Python, critic_step."""
    raise TypeError("kernel._critic_pairs runs in compiled code only; from Python call kernel.critic_step")


@njit(inline="always")
def _critic_of(model, sat, rot, obstacles, P, st, C, pi, pj, pd, cnt, cs, wd, z6):
    """_critic_pairs with P's variant as constants: model, saturate, rotation (P.rotation_gain != 0) and obstacles
    (any in P.obstacles)."""
    p, active = st.p, st.active
    k = potential_gradient(p, active, pi, pj, pd, cnt, P.R_rep, P.r, st.V, st.gV)  # (10) with range R_rep <= R
    if k >= 0:
        C.ints[FIRST_I], C.ints[FIRST_J], C.floats[BAD_D] = pi[k], pj[k], pd[k]
        return UNDEFINED
    O = P.obstacles
    if obstacles:  # static obstacles within R_o: (10) on the surface distance, the robot's term alone
        bad = np.empty(2)
        i = _ob.obstacle_potential(
            p, active, O.sense, O.kind, O.geo, O.safe, O.origin, O.h, O.gx, O.gy, O.start, O.items, st.V, st.gV, bad
        )
        if i >= 0:  # FIRST_J = -1 - obstacle index marks an obstacle
            C.ints[FIRST_I], C.ints[FIRST_J], C.floats[BAD_D] = i, -1 - int(bad[0]), bad[1]
            return UNDEFINED
    n_ext = P.extrapolation.shape[0]
    k0 = (C.ints[K] * P.extrap_q) % n_ext if n_ext > 0 else 0  # this control step's extrapolation states, in turn
    _robots(P, st, k0, wd, z6, cs)
    if not obstacles and model == INTEGRATOR and sat and rot:  # anticipation (docs/saturation.md, round 5)
        unslide2(p, active, pi, pj, pd, cnt, P.R_rep, st.gV, st.W, z6, P.vmax, st.u)
        steer2(p, active, pi, pj, pd, cnt, P.R, P.R_rep, st.gV, st.u)
    if obstacles and model == INTEGRATOR and sat and rot:  # the roundabout's sense
        obstacle_sense2(
            st.W,
            p,
            active,
            st.gV,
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
            P.vmax,
            P.rotation_gain,
            st.u,
        )
    if obstacles and model == UNICYCLE and sat and rot:  # the roundabout at obstacles
        _ob.obstacle_turn(
            p,
            st.th,
            st.goals,
            active,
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
            P.rotation_gain,
            P.wmax,
            _ob.TURN_FADE,
            st.u,
        )
    return RUNNING


# -- the audit: centre and swept distance of every pair, every physics step --------------------


VERLET_SKIN = 0.1  # the audit's neighbour list holds the pairs within (1 + VERLET_SKIN) x the radius it needs


@njit
def neighbour_list(N):
    """The audit's Verlet list for N robots (``listed_pairs``): (pair i, pair j, the positions p_ref and the
    active flags at which it was built, ints [pair count, built], floats [radius it was built with])."""
    cap = max(16 * N, 16)
    return (
        np.empty(cap, np.int64),
        np.empty(cap, np.int64),
        zeroed(np.empty((N, 2))),
        zeroed(np.empty(N, np.bool_)),
        zeroed(np.empty(2, np.int64)),
        zeroed(np.empty(1)),
    )


@njit(inline="always")
def _copy_rows(dst, src):
    """dst[:] = src for (N, 2) arrays of the same shape, as an element loop: an array-to-array slice assignment
    makes numba compile its shape-mismatch message (string formatting, ~20 extra compiled functions and a few s
    of the first compile, docs/performance.md "Kernel compile time")."""
    for i in range(src.shape[0]):
        dst[i, 0], dst[i, 1] = src[i, 0], src[i, 1]


@njit
def listed_pairs(p, active, radius, nl, ws):
    """pairs_within(p, active, radius, False, ws) - the same pairs and distances, in the list's order - from
    the Verlet list nl (a neighbour_list), which is rebuilt on the grid with (1 + VERLET_SKIN) radius when
    it cannot hold them: a pair within radius now was within radius + 2 d of the positions p_ref the list
    was built at (d = the largest displacement of an active robot since), so the list holds every such pair
    while radius + 2 d <= the radius it was built with and no robot became active since.
    Returns ((idx, pi, pj, pd), count, nl) like pairs_within (ws and nl are replaced when they grow)."""
    li, lj, pref, aref, ni, nf = nl
    N = p.shape[0]
    ok = ni[1] == 1
    d2 = 0.0
    for i in range(N):
        if not ok:
            break
        if active[i]:
            dx, dy = p[i, 0] - pref[i, 0], p[i, 1] - pref[i, 1]
            d2 = max(d2, dx * dx + dy * dy)
            ok = aref[i]
    if not (ok and radius + 2.0 * np.sqrt(d2) <= nf[0]):
        rb = (1.0 + VERLET_SKIN) * radius
        # dense = N < 0, i.e. False, but typed bool: the literal False would make numba compile a second
        # pairs_within for Literal[bool](False) (~1.5 s of the first compile, docs/performance.md)
        ws, cnt = pairs_within(p, active, rb, N < 0, ws)
        if len(li) < cnt:
            li, lj = np.empty(2 * cnt, np.int64), np.empty(2 * cnt, np.int64)
        wi, wj = ws[1], ws[2]
        for k in range(cnt):  # element loops, not slice copies: see _copy_rows
            li[k], lj[k] = wi[k], wj[k]
        _copy_rows(pref, p)
        for i in range(N):
            aref[i] = active[i]
        ni[0], ni[1], nf[0] = cnt, 1, rb
        nl = (li, lj, pref, aref, ni, nf)
    idx, pi, pj, pd = ws
    if len(pi) < ni[0]:
        pi, pj, pd = np.empty(ni[0], np.int64), np.empty(ni[0], np.int64), np.empty(ni[0])
    r2 = radius * radius
    cnt = 0
    for k in range(ni[0]):
        i, j = li[k], lj[k]
        if active[i] and active[j]:
            dx, dy = p[i, 0] - p[j, 0], p[i, 1] - p[j, 1]
            d = dx * dx + dy * dy
            if d <= r2:
                pi[cnt], pj[cnt], pd[cnt] = i, j, np.sqrt(d)
                cnt += 1
    return (idx, pi, pj, pd), cnt, nl


@njit
def audit_step(p0, p1, active, t, r, R, C, ws, dense, nl):
    """Audit the step p0 -> p1 (positions (N, 2)) ending at time t against r (candidate pairs within R);
    C: Counters (running minima, violation counts, the first violation).

    Returns (violation count, (ws, count), nl): the candidate pairs at p1 it used, which are every active
    pair within R (the next control step's neighbours at these positions) and more, and the Verlet list
    nl (a neighbour_list(N), kept across the steps of one trajectory).
    Swept distance: closest approach of the two straight segments p_i(0)->p_i(1), p_j(0)->p_j(1).
    dense: all pairs (the loop uses it up to DENSE_MAX robots); else the pairs whose centres end within
    R + reach (reach = twice the largest displacement): no other pair can violate or lower the running
    minima while they are below R (a pair's swept distance is at least its end distance - reach); they come
    from nl (listed_pairs), which saves the grid scan on most steps.
    """
    ist, fst = C.ints, C.floats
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
    if first:  # the step's start is a sample too
        (_, pi, pj, pd), cnt = pairs_within(p0, active, radius, dense, ws)
        for k in range(cnt):
            fst[MIN_DIST] = min(fst[MIN_DIST], pd[k])
    if dense:
        ws, cnt = pairs_within(p1, active, radius, dense, ws)
    else:
        ws, cnt, nl = listed_pairs(p1, active, radius, nl, ws)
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
        ds = min(np.sqrt(cx * cx + cy * cy), dc)  # the segment's end is the sample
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
            ist[FIRST_KIND] = 0 if pd[worst] <= r else 1  # 0 centre, 1 swept
            fst[FIRST_T], fst[FIRST_D] = t, worst_d
    return nbad, (ws, cnt), nl


# -- the loop ------------------------------------------------------------------------------


@njit
def _read(qpos, qx, qy, qth, has_heading, p, th, cs):
    """p (N, 2), th (N,) and cs (N, 2) = cos, sin of th (has_heading) from qpos at the robots' addresses qx,
    qy, qth; False if not finite. Arrays and a flag, not P and M: it runs every physics step."""
    ok = True
    for i in range(len(qx)):
        p[i, 0], p[i, 1] = qpos[qx[i]], qpos[qy[i]]
        if has_heading:
            th[i] = qpos[qth[i]]
            cs[i, 0], cs[i, 1] = np.cos(th[i]), np.sin(th[i])
            ok = ok and np.isfinite(th[i])
        ok = ok and np.isfinite(p[i, 0]) and np.isfinite(p[i, 1])
    return ok


@njit
def read_and_arrive(P, M, st, C):
    """Read st.p, st.th from qpos (False if not finite); with P.removes (Section IV-B) robots inside their goal
    region leave the scene: inactive, no contacts, commands 0."""
    return _read_and_arrive(P, M, st, C, np.empty((len(M.qx), 2)))


@compiled_only
def _read_and_arrive(P, M, st, C, cs):
    """read_and_arrive, also writing cs (N, 2) = cos, sin of st.th (the loop's, for the whole physics step)."""
    if not _read(M.qpos, M.qx, M.qy, M.qth, P.has_heading, st.p, st.th, cs):
        return False
    if P.removes:
        p, goals, active, u = st.p, st.goals, st.active, st.u
        for i in range(len(M.qx)):
            if active[i] and (p[i, 0] - goals[i, 0]) ** 2 + (p[i, 1] - goals[i, 1]) ** 2 <= P.goal_radius**2:
                active[i] = False
                st.arrival[i] = C.floats[TIME]
                M.geom_contype[M.hull_geom[i]] = 0
                M.geom_conaffinity[M.hull_geom[i]] = 0
                u[i, 0] = u[i, 1] = 0.0
                for c in range(M.act.shape[1]):
                    M.ctrl[M.act[i, c]] = 0.0
    return True


@njit
def limit(P, u):
    """The robots' own limits on the commands, in place: integrator ||u|| <= vmax (scaled onto the disc);
    unicycle |v| <= vmax, |omega| <= wmax. The actuators' ctrlrange repeats them as a backstop."""
    vmax, wmax = P.vmax, P.wmax
    for i in range(u.shape[0]):
        if not P.has_heading:
            s = np.sqrt(u[i, 0] * u[i, 0] + u[i, 1] * u[i, 1])
            if s > vmax:
                u[i, 0] *= vmax / s
                u[i, 1] *= vmax / s
        else:
            u[i, 0] = min(vmax, max(-vmax, u[i, 0]))
            u[i, 1] = min(wmax, max(-wmax, u[i, 1]))


@njit(inline="always")
def write_ctrl(ctrl, act, u, cs, drive_unicycle):
    """Commands to the actuators: integrator (v_x, v_y) servos; unicycle (v, omega) -> the x/y velocity
    servos (v cos th, v sin th) (no-slip: zero velocity across the heading; cs (N, 2) = cos, sin of th) and
    the yaw-rate servo."""
    for i in range(act.shape[0]):
        if drive_unicycle:
            ctrl[act[i, 0]] = u[i, 0] * cs[i, 0]
            ctrl[act[i, 1]] = u[i, 0] * cs[i, 1]
            ctrl[act[i, 2]] = u[i, 1]
        else:
            ctrl[act[i, 0]] = u[i, 0]
            ctrl[act[i, 1]] = u[i, 1]


@compiled_only
def _log(P, L, C, st, t, pi, pj, pd, cnt, cs):
    """One row of the decimated log L: state, weights, commands, ||z~_i||, the closest active pair among
    the candidate pairs (every pair up to DENSE_MAX robots, else those within R + reach; inf if none). A full
    log takes no more rows (compiled code does not check bounds: a caller that keeps calling run_kept after
    FINISHED, which logs on each call, wrote past the buffer)."""
    ist = C.ints
    p, th, W, u, active, goals, goal_th = st.p, st.th, st.W, st.u, st.active, st.goals, st.goal_th
    s = ist[NLOG]
    if s >= L.time.shape[0]:
        return
    N = p.shape[0]
    has_h, hfix = P.has_heading, P.heading_fixed
    L.time[s] = t
    worst = 0.0
    for i in range(N):
        L.positions[s, i, 0], L.positions[s, i, 1] = p[i, 0], p[i, 1]
        if P.has_heading:
            L.headings[s, i] = th[i]
        for c in range(W.shape[1]):
            L.weights[s, i, c] = W[i, c]
        L.controls[s, i, 0], L.controls[s, i, 1] = u[i, 0], u[i, 1]
        L.active[s, i] = active[i]
        gx, gy = goals[i, 0], goals[i, 1]
        x, y, c, s_, _, _ = _error_cs(has_h, hfix, p[i, 0], p[i, 1], cs[i, 0], cs[i, 1], gx, gy, goal_th[i])
        e2 = x * x + y * y + c * c + s_ * s_
        L.errors[s, i] = np.sqrt(e2)
        if active[i]:
            worst = max(worst, np.sqrt(e2))
    L.max_error[s] = worst
    dmin = np.inf
    for k in range(cnt):
        if active[pi[k]] and active[pj[k]]:
            dmin = min(dmin, pd[k])
    L.min_distance[s] = dmin
    ist[NLOG] = s + 1


def _audit_obstacles_variant(variant):
    """_audit_obstacles' implementation for a Params variant: nothing compiled without obstacles."""
    if not variant[3]:
        return lambda P, p0, p1, active, ist, fst: 0

    def impl(P, p0, p1, active, ist, fst):
        O = P.obstacles
        return _ob.audit_obstacles(
            p0,
            p1,
            active,
            O.kind,
            O.geo,
            O.safe,
            O.origin,
            O.h,
            O.gx,
            O.gy,
            O.start,
            O.items,
            O.reach,
            ist[OBS_NVIOL:OBS_CONTACTS],
            fst[OBS_MIN_DIST:],
            fst[TIME],
        )

    return impl


@by_variant(_audit_obstacles_variant)
def _audit_obstacles(P, p0, p1, active, ist, fst):
    """The step p0 -> p1 of every active robot against P.obstacles (obstacles.audit_obstacles, counters in C.ints /
    C.floats = ist, fst); the violation count. Compiled code only (run's, in P's variant)."""
    raise TypeError("kernel._audit_obstacles runs in compiled code only (inside kernel.run)")


def _guard_step_variant(variant):
    """_guard_step's implementation for a Params variant: nothing compiled without the guard."""
    model, _, _, obstacles, guard = variant
    if not guard:
        return lambda P, M, p, vel, cs, active, u, pi, pj, pd, cnt: None
    # the guard's model (P.guard.unicycle: the unicycle's, or a generic type's drive, not known here) and obstacles
    # as constants: filter_step's other branches are not compiled
    filter_step = _gs.filter_step_for({INTEGRATOR: False, UNICYCLE: True}.get(model), bool(obstacles))

    def impl(P, M, p, vel, cs, active, u, pi, pj, pd, cnt):
        for i in range(p.shape[0]):
            vel[i, 0], vel[i, 1] = M.qvel[M.dx[i]], M.qvel[M.dy[i]]
        filter_step(P.guard, p, vel, cs, active, u, pi, pj, pd, cnt, P.obstacles)

    return impl


@by_variant(_guard_step_variant)
def _guard_step(P, M, p, vel, cs, active, u, pi, pj, pd, cnt):
    """Beyond the paper: the sampled-data guard (guard_step.filter_step, safety.guard) on the commands u after (21),
    from the measured velocities (vel (N, 2) scratch); keeps pairs apart between samples. Compiled code only (run's,
    in P's variant: nothing without P.guard.on)."""
    raise TypeError("kernel._guard_step runs in compiled code only (inside kernel.run)")


def run(k_end, mj_step, P, M, st, C, L):
    """Control steps C.ints[K] .. k_end - 1 of the episode (all of them with k_end > P.n_ctrl).

    mj_step: MuJoCo's C function (mj_step_function(); a ctypes function is an argument of its own, as numba
    cannot cache it inside a tuple); P: Params; M: MjViews; st: RobotState; C: Counters; L: Logs.
    Per control step: arrivals (unicycles leave the scene), Algorithm 1 and the guard if P.guard.on (unless
    P.external: then u is given and exactly one control step runs), a log row every log_every steps and at the
    end, the commands, substeps physics steps each audited. Returns the status: RUNNING (k_end reached),
    FINISHED, VIOLATION (stop_on_violation), NONFINITE (ints[BAD_WHAT], ints[BAD_ROBOT]; BAD_MUJOCO: one of
    MuJoCo's instability warning counters ``M.warnings[M.bad_warnings]`` went up) or UNDEFINED (a sensed pair
    within r).

    A Python function over the compiled run_kept and loop_scratch (not compiled itself: a compiled caller of run_kept
    would have numba link, optimise and emit the whole loop a second time in its first compile, ~10 % of it;
    docs/performance.md "Kernel compile time"). compile_calls(...) lists the compiled functions it calls.
    """
    return run_kept(k_end, mj_step, P, M, st, C, L, loop_scratch(st))


def compile_calls(k_end, mj_step, P, M, st, C, L) -> list:
    """(dispatcher, arguments) of the compiled functions run(k_end, mj_step, P, M, st, C, L) calls, in the order
    compiled.ensure_compiled compiles them (the arguments a function of no arguments where they need the
    previous ones compiled: run_kept's scratch is loop_scratch's result)."""
    return [
        (loop_scratch, (st,)),
        (run_kept, lambda: (k_end, mj_step, P, M, st, C, L, loop_scratch(st))),
    ]


@_structref.register
class LoopScratchType(_nbtypes.StructRef):
    def preprocess_fields(self, fields):
        return tuple((name, _nbtypes.unliteral(t)) for name, t in fields)


class LoopScratch(_structref.StructRefProxy):
    """run's scratch (loop_scratch): cs (N, 2) cos, sin of th; _robots' wd (N, eta), z6 (N, 6); the guard's vel (N, 2);
    the candidate pairs ws (a workspace(N)) and their count cnt (-1: none yet); the audit's Verlet list nl."""


_structref.define_proxy(LoopScratch, LoopScratchType, ["cs", "wd", "z6", "vel", "ws", "cnt", "nl"])


@njit
def loop_scratch(st):
    """A fresh LoopScratch for the robots of RobotState st (run's per-call set-up)."""
    N = st.p.shape[0]
    return LoopScratch(
        zeroed(np.empty((N, 2))),
        np.empty(st.W.shape),
        np.empty((N, 6)),
        zeroed(np.empty((N, 2))),
        workspace(N),
        -1,
        neighbour_list(N),
    )


@njit
def run_kept(k_end, mj_step, P, M, st, C, L, X):
    """run with its scratch X (a loop_scratch(st)) from the caller. In the external mode (one control step a call) a
    caller that keeps X across one episode's calls saves the set-up of each call: the arrays, the candidate pairs'
    scan (the last call's audit's pairs are this call's) and the Verlet list's rebuild. Valid while only run moves
    the robots between the calls."""
    ist, fst = C.ints, C.floats
    p, th, p_prev, u, W, active, goals = st.p, st.th, st.p_prev, st.u, st.W, st.active, st.goals
    N = len(M.qx)
    dense = N <= DENSE_MAX
    qpos, qx, qy, qth, has_heading = M.qpos, M.qx, M.qy, M.qth, P.has_heading
    cs = X.cs  # cos, sin of th: read with it every physics step
    wd, z6 = X.wd, X.z6  # _robots' scratch
    vel = X.vel  # the guard's measured planar velocities
    _read(qpos, qx, qy, qth, has_heading, p, th, cs)
    # candidate pairs at the current positions: here (or the last call's audit's), then from each physics step's audit
    ws, cnt, nl = X.ws, X.cnt, X.nl
    if cnt < 0:
        ws, cnt = pairs_within(p, active, np.inf if dense else P.R, dense, ws)
    while ist[K] < k_end:
        k = ist[K]
        if not _read_and_arrive(P, M, st, C, cs):
            ist[BAD_WHAT] = BAD_STATE
            return NONFINITE
        t = fst[TIME]
        any_active, all_reached = False, True
        for i in range(N):
            if active[i]:
                any_active = True
                all_reached = all_reached and (
                    (p[i, 0] - goals[i, 0]) ** 2 + (p[i, 1] - goals[i, 1]) ** 2 <= P.reach_tol**2
                )
        last = k == P.n_ctrl or not any_active or ist[STOPPED] == 1 or (P.end_when_reached and all_reached)
        if not last and not P.external:
            if _critic_pairs(P, st, C, ws[1], ws[2], ws[3], cnt, cs, wd, z6) == UNDEFINED:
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
            _guard_step(P, M, p, vel, cs, active, u, ws[1], ws[2], ws[3], cnt)  # P.guard.on: after (21)
        if not last:
            limit(P, u)  # the log holds the commands the actuators get
        if k % P.log_every == 0 or last:
            _log(P, L, C, st, t, ws[1], ws[2], ws[3], cnt, cs)
        if last:
            return VIOLATION if ist[STOPPED] == 1 else FINISHED
        for s in range(P.substeps):
            write_ctrl(M.ctrl, M.act, u, cs, P.drive_unicycle)  # the held command, at the current heading
            _copy_rows(p_prev, p)
            mj_step(M.m_addr, M.d_addr)
            fst[TIME] = fst[TIME] + P.timestep
            ist[STEPS] += 1
            ist[CONTACTS] += int(M.sensordata[M.contact_adr])
            if M.obstacle_contact_adr >= 0:
                ist[OBS_CONTACTS] += int(M.sensordata[M.obstacle_contact_adr])
            for w in M.bad_warnings:
                if M.warnings[w] > 0:
                    ist[K] += 1
                    ist[BAD_WHAT] = BAD_MUJOCO
                    return NONFINITE
            if not _read(qpos, qx, qy, qth, has_heading, p, th, cs):
                ist[K] += 1
                ist[BAD_WHAT] = BAD_STATE
                return NONFINITE
            nbad, (ws, cnt), nl = audit_step(p_prev, p, active, fst[TIME], P.r, P.R, C, ws, dense, nl)
            nbad += _audit_obstacles(P, p_prev, p, active, ist, fst)  # every robot's step against the obstacles
            if nbad and P.stop_on_violation:
                ist[STOPPED] = 1
                break
        ist[K] += 1
        if P.external:
            X.ws, X.cnt, X.nl = ws, cnt, nl  # the next call's candidate pairs and Verlet list
            return RUNNING
    return RUNNING


# -- per-robot views for mj_saferl.envs ----------------------------------------------------------


@njit
def error_vectors(P, p, th, goals, goal_th, out):
    """z~_i = z_i - z^d_i of every robot into out (N, 2) integrator (x, y) / (N, 4) unicycle (x, y,
    cos th - cos th^d, sin th - sin th^d), the error the critic sees (Section IV-B)."""
    has_h, hfix, uni = P.has_heading, P.heading_fixed, P.model == UNICYCLE
    for i in range(p.shape[0]):
        x, y, c, s, _, _ = _error_s(has_h, hfix, p[i, 0], p[i, 1], th[i], goals[i, 0], goals[i, 1], goal_th[i])
        out[i, 0], out[i, 1] = x, y
        if uni:
            out[i, 2], out[i, 3] = c, s


@njit
def repulsive_control(P, st, out):
    """The potential's part of (21), -1/2 g^T dV_ii/dz~ (st.gV = dV_ii/dp_i from critic_step), of every active
    robot into out (N, 2); 0 for inactive rows. The weight part of (21) is left out (W^ = 0)."""
    integ, has_h, hfix = P.model == INTEGRATOR, P.has_heading, P.heading_fixed
    W0 = np.zeros((1, 3 if integ else 10))
    p, gV, th, goals, goal_th, active = st.p, st.gV, st.th, st.goals, st.goal_th, st.active
    for i in range(p.shape[0]):
        if not active[i]:
            out[i, 0] = out[i, 1] = 0.0
            continue
        x, y, c, s, C, S = _error_s(has_h, hfix, p[i, 0], p[i, 1], th[i], goals[i, 0], goals[i, 1], goal_th[i])
        if integ:
            out[i, 0], out[i, 1] = _control2(W0, 0, x, y, gV[i, 0], gV[i, 1])
        else:
            out[i, 0], out[i, 1] = _control4(W0, 0, x, y, c, s, C, S, gV[i, 0], gV[i, 1])
