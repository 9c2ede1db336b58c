"""The per-episode metrics of a recorded trajectory (arrival, path, cost, deadlock): pure functions of
the episode log."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

# -- per-episode metrics of a recorded trajectory ----------------------------------------------
#
# The log is sampled at times t_0 < ... < t_{S-1}; segment k runs from sample k to sample k + 1 and
# counts for robot i while active[k, i] (the robot's active time). One quadrature rule throughout:
# the control is held over a segment (controls[k] is applied from t_k on), so ||u||^2 is a left
# Riemann sum; the state is continuous, so ||z~||^2 is the trapezoid rule. For a control decaying at
# rate lam (1/s) the left sum over-estimates its integral by a factor ~ 1 + lam dt (1 % at lam = 1/s,
# dt = 0.01 s); the trapezoid term is accurate to ~ (lam dt)^2 / 3. When log_interval is longer than
# the control period the control also changes within a segment, and the left sum samples it.

METRIC_COLUMNS: dict[str, type] = {
    "success": bool,
    "fraction_at_goal": float,
    "violations": int,
    "min_distance": float,
    "min_swept_distance": float,
    "robot_contacts": int,
    "makespan": float,
    "mean_time_to_goal": float,
    "path_length": float,
    "path_ratio": float,
    "control_effort": float,
    "cost_J": float,
    "cost_ratio": float,
    "deadlock": bool,
    "deadlock_time": float,
    "wall_per_sim_second": float,
    "obstacle_violations": int,
    "obstacle_contacts": int,
    "min_obstacle_swept_distance": float,
}
LOG_KEYS = ("time", "positions", "controls", "errors", "active")
TIME_SLACK = 1e-9  # s, rounding of the sample times when comparing a duration with the deadlock window
DEADLOCK_WINDOW = 5.0  # s, the window over which pending robots must make net progress toward their goals
DEADLOCK_SPEED = 0.01  # m/s, the net progress per pending robot the window asks for ...
DEADLOCK_FRACTION = 0.1  # ... or this fraction of its remaining distance, whichever is less


class _Traj(NamedTuple):
    t: np.ndarray  # (S,) s
    p: np.ndarray  # (S, N, 2) m
    u: np.ndarray  # (S, N, m)
    e: np.ndarray  # (S, N) ||z~||, float64
    active: np.ndarray  # (S, N) bool


def _traj(log) -> _Traj:
    """The validated arrays of an episode log (a _Traj passes through unchanged)."""
    if isinstance(log, _Traj):
        return log
    missing = [k for k in LOG_KEYS if k not in log]
    if missing:
        raise ValueError(f"log: missing keys {missing}, expected an episode log with the keys {list(LOG_KEYS)}")
    t, p, u, e, act = (np.asarray(log[k]) for k in LOG_KEYS)
    if t.ndim != 1 or len(t) < 1:
        raise ValueError(f"log['time']: got shape {t.shape}, expected (S,) with S >= 1")
    S = len(t)
    if p.ndim != 3 or p.shape[0] != S or p.shape[1] < 1 or p.shape[2] != 2:
        raise ValueError(f"log['positions']: got shape {p.shape}, expected (S, N, 2) = ({S}, N, 2) with N >= 1")
    N = p.shape[1]
    if u.ndim != 3 or u.shape[:2] != (S, N):
        raise ValueError(f"log['controls']: got shape {u.shape}, expected (S, N, m) = ({S}, {N}, m)")
    for name, a in (("errors", e), ("active", act)):
        if a.shape != (S, N):
            raise ValueError(f"log[{name!r}]: got shape {a.shape}, expected (S, N) = ({S}, {N})")
    bad = np.flatnonzero(~(np.diff(t) > 0))
    if bad.size:
        k = int(bad[0])
        raise ValueError(
            f"log['time']: got time[{k + 1}] = {t[k + 1]!r} after time[{k}] = {t[k]!r}, "
            "expected strictly increasing sample times"
        )
    return _Traj(np.asarray(t, float), np.asarray(p, float), u, np.asarray(e, float), np.asarray(act, bool))


def _goals(goals, n: int) -> np.ndarray:
    try:
        g = np.asarray(goals, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"goals: got {type(goals).__name__}, expected an (N, 2) = ({n}, 2) array of numbers") from None
    if g.shape != (n, 2):
        raise ValueError(f"goals: got shape {g.shape}, expected (N, 2) = ({n}, 2) for the N robots of the log")
    return g


def _removes(config) -> bool:
    """Robots of this type leave the scene at their goal region (the unicycle of Section IV-B)."""
    return _robot(config).removes_at_goal


def _robot(config):
    from ..config import ConfigError
    from ..robots import get_robot

    try:
        return get_robot(config.dynamics)
    except ConfigError as exc:  # name the argument: config.dynamics
        raise ValueError(f"config.{exc}") from None


def _summary(summary: dict, key: str):
    if key not in summary:
        raise ValueError(f"summary: missing key {key!r}, expected an episode summary")
    return summary[key]


def _ratio(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    """num / den, NaN where den == 0."""
    return np.divide(num, den, out=np.full(np.shape(num), np.nan), where=den != 0)


def _mean(x: np.ndarray) -> float:
    """Mean over the robots where x is defined (not NaN); NaN if it is defined for none."""
    x = x[~np.isnan(x)]
    return float(x.mean()) if x.size else float("nan")


def _near_goal(tr: _Traj, config, goals) -> np.ndarray:
    """(S, N) at goal at each sample: integrator within reach_tolerance of its goal; unicycle
    inactive (it entered its goal region and left the scene) or within goal_radius."""
    dist = _norms(tr.p - _goals(goals, tr.p.shape[1]))
    if not _removes(config):
        return dist <= config.reach_tolerance
    return (dist <= config.goal_radius) | ~tr.active


def _norms(d: np.ndarray) -> np.ndarray:
    """Euclidean norms over the last axis."""
    return np.sqrt(np.einsum("...k,...k->...", d, d))


def _segments(tr: _Traj) -> np.ndarray:
    """(S-1, N) m, length of the straight segment from sample k to k + 1."""
    return _norms(tr.p[1:] - tr.p[:-1])


def _held(tr: _Traj) -> np.ndarray:
    """(S-1, N) s, duration of segment k where the robot is active at sample k, else 0."""
    return np.diff(tr.t)[:, None] * tr.active[:-1]


def time_to_goal(log, config, goals) -> np.ndarray:
    """(N,) s, NaN for a robot not at goal at the final sample.

    Integrator: the first sample time from which the robot stays within ``reach_tolerance`` of its
    goal until the final sample. Unicycle: the first sample time at which it is inactive (entered
    its goal region) or within ``goal_radius`` of its goal; the log records the arrival at the first
    sample at or after it, so up to one log_interval late.
    """
    tr = _traj(log)
    near = _near_goal(tr, config, goals)
    S = len(tr.t)
    if not _removes(config):
        out_rev = ~near[::-1]
        first = np.where(out_rev.any(axis=0), S - np.argmax(out_rev, axis=0), 0)  # after the last sample outside
    else:
        first = np.argmax(near, axis=0)
    return np.where(near[-1], tr.t[np.minimum(first, S - 1)], np.nan)


def at_goal(log, config, goals) -> np.ndarray:
    """(N,) bool, robot at goal at the end: integrator within ``reach_tolerance`` of its goal at the
    final sample; unicycle entered its goal region (active turned False) or within ``goal_radius``
    at the final sample. Equals ``~isnan(time_to_goal(...))``."""
    return ~np.isnan(time_to_goal(log, config, goals))


def path_length(log) -> np.ndarray:
    """(N,) m, sum of the straight segment lengths between consecutive samples, segment k counted
    while the robot is active at sample k."""
    tr = _traj(log)
    return np.sum(_segments(tr) * tr.active[:-1], axis=0)


def path_ratio(log, goals) -> np.ndarray:
    """(N,) path_length / ||p_i(t_0) - goal_i|| (the straight line from the first sample to the
    goal), NaN where that distance is 0. Below 1 for a robot that stopped short of its goal (a
    unicycle stops at its goal region's boundary, goal_radius from the goal)."""
    tr = _traj(log)
    g = _goals(goals, tr.p.shape[1])
    return _ratio(path_length(tr), _norms(tr.p[0] - g))


def control_effort(log) -> np.ndarray:
    """(N,) int ||u_i||^2 dt over the robot's active time (units of u squared times s: m^2/s for the
    integrator; the unicycle mixes (m/s)^2 and (rad/s)^2), as the left Riemann sum
    sum_k ||u_i(t_k)||^2 (t_{k+1} - t_k) over the segments where robot i is active at sample k."""
    tr = _traj(log)
    return np.einsum("skm,skm,sk->k", tr.u[:-1], tr.u[:-1], _held(tr), dtype=float)


def cost_J(log) -> np.ndarray:
    """(N,) the paper's cost J_i = int (||z~_i||^2 + ||u_i||^2) dt over the robot's active time:
    ``control_effort`` (left Riemann sum, held control) plus the trapezoid rule for ||z~||^2,
    sum_k (e_k^2 + e_{k+1}^2) / 2 (t_{k+1} - t_k) over the segments where robot i is active at sample k."""
    tr = _traj(log)
    e2 = tr.e**2
    return control_effort(tr) + np.sum(0.5 * (e2[:-1] + e2[1:]) * _held(tr), axis=0)


def cost_ratio(log, config) -> np.ndarray:
    """(N,) integrator: J_i / V*(z~_i(t_0)) with V*(z~) = ||z~||^2, the optimal cost of the
    unconstrained problem (NaN where z~_i(t_0) = 0); unicycle: NaN."""
    tr = _traj(log)
    if _robot(config).kernel_model != "integrator":  # V* = ||z~||^2 is the integrator's (f = 0)
        return np.full(tr.p.shape[1], np.nan)
    return _ratio(cost_J(tr), tr.e[0] ** 2)


def deadlock(
    log,
    config,
    goals,
    window: float = DEADLOCK_WINDOW,
    speed: float = DEADLOCK_SPEED,
    fraction: float = DEADLOCK_FRACTION,
) -> tuple[bool, float]:
    """(deadlocked, start time in s or NaN): no net progress toward the goals over a window.

    A window runs from a sample t_k to the first sample t_k' >= t_k + ``window``. The robots it
    judges are those pending at t_k (active and not at goal, at goal as in :func:`time_to_goal`'s
    per-sample rule); each should close its distance d_i to its goal by

        need_i = min(speed (t_k' - t_k), fraction d_i(t_k))

    (``speed`` m/s of net progress, or a ``fraction`` of what is left: an exponential approach at
    any rate above -ln(1 - fraction) / window is progress, however slow its speed). The window is
    stalled when sum_i (d_i(t_k) - d_i(t_k')) < sum_i need_i over those robots: a stall (nobody
    moving) and a livelock (moving, e.g. circling, without getting closer) alike, while a team in
    which some robots still make progress is not. Deadlocked when some window is stalled; the time is
    the start of the first one. Windows that would end after the last sample are not judged.
    """
    if not (window > 0 and speed > 0 and 0 < fraction <= 1):
        raise ValueError(
            f"deadlock: got window = {window!r}, speed = {speed!r}, fraction = {fraction!r}, "
            "expected window, speed > 0 and 0 < fraction <= 1"
        )
    tr = _traj(log)
    dist = _norms(tr.p - _goals(goals, tr.p.shape[1]))  # (S, N) m
    pending = tr.active & ~_near_goal(tr, config, goals)  # (S, N) should still be moving
    end = np.searchsorted(tr.t, tr.t + window - TIME_SLACK)  # first sample >= t_k + window
    k = np.flatnonzero(end < len(tr.t))
    if not k.size:
        return False, float("nan")
    kk = end[k]
    P = pending[k]
    need = np.minimum(speed * (tr.t[kk] - tr.t[k])[:, None], fraction * dist[k])
    progress = np.where(P, dist[k] - dist[kk], 0.0).sum(axis=1)
    stalled = P.any(axis=1) & (progress < np.where(P, need, 0.0).sum(axis=1))
    if not stalled.any():
        return False, float("nan")
    return True, float(tr.t[k[np.argmax(stalled)]])


def wall_per_sim_second(summary: dict) -> float:
    """Wall-clock seconds of the episode loop per simulated second (summary wall_seconds /
    sim_seconds; NaN if no time was simulated)."""
    wall, sim = float(_summary(summary, "wall_seconds")), float(_summary(summary, "sim_seconds"))
    return wall / sim if sim > 0 else float("nan")


def per_robot_metrics(log, config, goals) -> dict[str, np.ndarray]:
    """The (N,) arrays that :func:`episode_metrics` averages: at_goal, time_to_goal, path_length,
    path_ratio, control_effort, cost_J, cost_ratio (definitions and units in the functions of
    the same names)."""
    tr = _traj(log)
    ttg = time_to_goal(tr, config, goals)
    return {
        "at_goal": ~np.isnan(ttg),
        "time_to_goal": ttg,
        "path_length": path_length(tr),
        "path_ratio": path_ratio(tr, goals),
        "control_effort": control_effort(tr),
        "cost_J": cost_J(tr),
        "cost_ratio": cost_ratio(tr, config),
    }


def _opt_float(v):
    return None if v is None else float(v)


def episode_metrics(
    log, summary: dict, config, goals, deadlock_window: float = DEADLOCK_WINDOW, deadlock_speed: float = DEADLOCK_SPEED
) -> dict:
    """One flat row with the keys and types of METRIC_COLUMNS.

    success: every robot at goal at the end; fraction_at_goal: the fraction that is (see
    :func:`at_goal`). violations, min_distance, min_swept_distance (m), robot_contacts: copied from
    the summary; obstacle_violations, obstacle_contacts, min_obstacle_swept_distance likewise.
    makespan: max time_to_goal (s), NaN unless every robot reached; mean_time_to_goal:
    mean over the robots that reached. path_length, path_ratio, control_effort, cost_J, cost_ratio:
    means over the robots where defined (see :func:`per_robot_metrics`). deadlock, deadlock_time:
    :func:`deadlock` with ``deadlock_window`` (s) and ``deadlock_speed`` (m/s).
    wall_per_sim_second: :func:`wall_per_sim_second`.
    """
    tr = _traj(log)
    r = per_robot_metrics(tr, config, goals)
    stalled, stall_time = deadlock(tr, config, goals, deadlock_window, deadlock_speed)
    return {
        "success": bool(r["at_goal"].all()),
        "fraction_at_goal": float(r["at_goal"].mean()),
        "violations": int(_summary(summary, "violations")),
        "min_distance": _opt_float(_summary(summary, "min_distance")),  # None: no pair (robots = 1)
        "min_swept_distance": _opt_float(_summary(summary, "min_swept_distance")),
        "robot_contacts": int(_summary(summary, "robot_contacts")),
        "makespan": float(np.max(r["time_to_goal"])),
        "mean_time_to_goal": _mean(r["time_to_goal"]),
        **{k: _mean(r[k]) for k in ("path_length", "path_ratio", "control_effort", "cost_J", "cost_ratio")},
        "deadlock": stalled,
        "deadlock_time": stall_time,
        "wall_per_sim_second": wall_per_sim_second(summary),
        # static obstacles (0 / None without): also counted in violations; contacts apart from robot_contacts
        "obstacle_violations": int(summary.get("obstacle_violations", 0)),
        "obstacle_contacts": int(summary.get("obstacle_contacts", 0)),
        "min_obstacle_swept_distance": float("nan")
        if summary.get("min_obstacle_swept_distance") is None
        else float(summary["min_obstacle_swept_distance"]),  # NaN: no obstacle
    }


# -- learning: how close the critic comes to the optimum (issue 12) ------------------------------


def weight_error(log, W_star) -> np.ndarray:
    """(S, N) ||W^_i(t_k) - W*||_inf over the logged samples; W_star: (eta,) or (N, eta), e.g. the integrator's
    ``QuadraticBasis(2).identity_weights()`` = [1, 0, 1]."""
    W = np.asarray(log["weights"], dtype=float)
    if W.ndim != 3:
        raise ValueError(f"log['weights']: got shape {W.shape}, expected (S, N, eta)")
    Ws = np.asarray(W_star, dtype=float)
    if Ws.shape not in ((W.shape[2],), W.shape[1:]):
        raise ValueError(f"W_star: got shape {Ws.shape}, expected ({W.shape[2]},) or {W.shape[1:]}")
    return np.max(np.abs(W - Ws), axis=2)


def optimal_cost_ratio(log, J_opt) -> np.ndarray:
    """(N,) J_i / J_opt_i: the recorded cost (:func:`cost_J`) over a given optimal cost (N,) of each robot's
    problem from its start (integrator: V*(z~(0)) = ||z~(0)||^2; unicycle: a numerical optimum,
    mj_saferl.experiments.optimal); NaN where J_opt_i = 0."""
    J = cost_J(log)
    Jo = np.asarray(J_opt, dtype=float)
    if Jo.shape != J.shape:
        raise ValueError(f"J_opt: got shape {Jo.shape}, expected {J.shape} (one per robot)")
    return _ratio(J, Jo)


def frozen_policy_ratio(W) -> np.ndarray:
    """(N,) worst-direction J / J* of the integrator policy u = -1/2 dphi^T W^ = -P z~ with W^ frozen (no
    learning, no neighbours), P = [[w0, w1/2], [w1/2, w2]]: along an eigenvector of P with eigenvalue lam,
    J = int (1 + lam^2) ||z~||^2 dt = (1 + lam^2) / (2 lam) ||z~(0)||^2 and J* = ||z~(0)||^2, so the ratio is
    max over the two eigenvalues of (1 + lam^2) / (2 lam) (1 at lam = 1; inf if P is not positive definite:
    the policy does not reach the goal from every start). W: (N, 3) or (3,)."""
    W = np.atleast_2d(np.asarray(W, dtype=float))
    if W.shape[1] != 3:
        raise ValueError(f"W: got shape {W.shape}, expected (N, 3) integrator weights [x^2, xy, y^2]")
    P = np.stack([np.stack([W[:, 0], W[:, 1] / 2], -1), np.stack([W[:, 1] / 2, W[:, 2]], -1)], -2)
    lam = np.linalg.eigvalsh(P)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(lam > 0, (1 + lam**2) / (2 * lam), np.inf)
    return r.max(axis=1)
