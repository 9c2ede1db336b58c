"""An independent reference of the Robotarium's barrier certificates on its home swap, and our ``cbf`` beside it.

    python scripts/robotarium_reference.py [--seeds 0-4] [--dynamics integrator,unicycle] [--ours] [--json F]

Written from reading robotarium_python_simulator v2.0.0 (rps/utilities/barrier_certificates.py,
transformations.py, controllers.py, robotarium_abc.py and rps/examples/barrier_certificates/{si,uni}_barriers.py),
not copied from it. Stepped in NumPy with the Robotarium's own kinematics and time step, no MuJoCo:

* Nominal: the example's position controller, dx = 0.8 (goal - p) clamped to ||dx|| <= 0.15 m/s.
* Single-integrator certificate (``si_barriers.py``): one centralised QP over all N robots,
  min sum_i ||u_i - dx_i||^2 s.t. for every pair -2 (p_i - p_j)^T (u_i - u_j) <= gamma h_ij^3 with
  h_ij = ||p_i - p_j||^2 - D^2 (D = 0.15 m, gamma = 100), four wall rows per robot
  (e.g. u_y <= 0.4 gamma (1.1 - D/2 - y)^3 for the +y wall of its [-1.7, 1.7] x [-1.1, 1.1] boundary) and an
  8-sided speed limit n_k^T u <= 0.2 cos(pi / 8) (k pi / 4 normals: the octagon inscribed in ||u|| <= 0.2).
  The Robotarium solves it with CVXOPT at reltol = feastol = 1e-2, 50 iterations; this reference solves it
  with Clarabel to 1e-8 (a failed solve commands zero, as there).
* Plants: ``integrator`` p+ = p + dt u (the certificate's own model, dt = 0.033 s); ``unicycle`` the
  Robotarium's: (v, w) mapped to wheel speeds (wheel radius 0.016 m, base 0.11 m), each clipped to
  0.2 / 0.016 rad/s, back to (v, w), then x+ = x + dt v cos th, y+ = y + dt v sin th, th+ = th + dt w.
* Unicycle controller (``uni_barriers.py``): dx -> (v, w) by si_to_uni_dyn (v = e^T dx, w = pi atan2(e_perp^T dx,
  e^T dx) / (pi / 2), e the heading), then the unicycle certificate: the point xi = p + d e (d = 0.03 m) moves
  with R(th) (v, d w); the single-integrator QP above on the xi with D = 0.12 + 2 d, gamma = 150, speed limit
  0.2 and the [-1.6, 1.6] x [-1, 1] boundary; back by v = e^T u, w = e_perp^T u / d.
  ``unicycle-si`` is the other example on the same robots: the single-integrator certificate on the centres,
  then si_to_uni_dyn (no look-ahead point: not a certificate for the unicycle).
  ``--split`` replaces the centralised QP by the decentralised split of our cbf's ``joint = false`` (robot i takes
  -2 (p_i - p_j)^T u_i <= gamma h^3 / 2 for each pair, j the other half): not the Robotarium's, a diagnosis.

Starts, goals and headings are those of our episodes (``make_episode`` of the ``robotarium-swap`` config of
the same seed). A robot counts as arrived the first time it is within 5 cm of its goal (our goal_radius /
reach_tolerance of the scenario; the Robotarium's robots stay in the arena, ours leave it on arrival, integrators
excepted); the swap completes when all have arrived within the 60 s cap. Reported: completion, time, the
smallest centre distance over the run (swept between samples; our r = 0.11 m is the hull contact) and the
Robotarium's own check (robots whose centres 0.025 m ahead are <= 0.135 m apart, in steps).

``--ours default,split,robotarium`` also runs our ``cbf`` in MuJoCo on the same configs (one process, one
episode at a time), with the option sets of ``OURS``: every set uses the Robotarium's projection distance for
unicycles; ``default`` is otherwise the shipped one (the centralised QP, linear alpha, gamma = 10), ``split`` the
decentralised form (``joint = false``), ``robotarium`` the centralised QP with the reference's alpha, gamma, D,
gain and nominal speed.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import mj_saferl  # noqa: E402
from mj_saferl.safety.audit import swept_min_distance  # noqa: E402
from mj_saferl.scenarios import make_episode  # noqa: E402
from mj_saferl.scenarios.robotarium import (  # noqa: E402
    BASE_LENGTH,
    MAX_LINEAR_VELOCITY,
    ROBOTARIUM,
    WHEEL_RADIUS,
)

TIME_STEP = 0.033  # s: ARobotarium.TIME_STEP
POSITION_GAIN, POSITION_LIMIT = 0.8, 0.15  # create_si_position_controller as the examples call it
SI = dict(safety=0.15, gamma=100.0, limit=0.2, boundary=(-1.7, 1.7, -1.1, 1.1))  # si_barriers.py
PROJECTION = 0.03  # m: uni_barriers.py projection_distance
UNI = dict(safety=0.12 + 2 * PROJECTION, gamma=150.0, limit=0.2, boundary=(-1.6, 1.6, -1.0, 1.0))
TURN_GAIN = math.pi  # si_to_uni_dyn angular_velocity_limit (a 90 degree error maps to pi rad/s)
WALL_SHARE = 0.4  # the boundary rows' gain is 0.4 gamma
COLLISION_DIAMETER, COLLISION_OFFSET = 0.135, 0.025  # the Robotarium's own collision check
MAX_WHEEL_VELOCITY = MAX_LINEAR_VELOCITY / WHEEL_RADIUS  # rad/s


def position_control(p: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """0.8 (goal - p) (N, 2), rows longer than 0.15 m/s scaled to it."""
    dx = POSITION_GAIN * (goals - p)
    n = np.linalg.norm(dx, axis=1)
    return dx * np.minimum(1.0, POSITION_LIMIT / np.maximum(n, 1e-300))[:, None]


class SiCertificate:
    """min sum ||u_i - dx_i||^2 s.t. the pair rows (gamma h^3), the wall rows and the octagon: one QP for all."""

    def __init__(self, safety: float, gamma: float, limit: float, boundary, split: bool = False):
        import clarabel
        import scipy.sparse

        self.D, self.gamma, self.limit, self.bp, self.split = safety, gamma, limit, boundary, split
        self.cl, self.sp = clarabel, scipy.sparse
        st = clarabel.DefaultSettings()
        st.verbose = False
        st.tol_gap_abs = st.tol_gap_rel = st.tol_feas = 1e-8
        self.settings = st
        ang = np.arange(8) * np.pi / 4
        self.octagon = np.column_stack([np.cos(ang), np.sin(ang)])
        self.failures = 0

    def __call__(self, dx: np.ndarray, p: np.ndarray) -> np.ndarray:
        n = len(p)
        rows, rhs = [], []
        for i in range(n - 1):
            for j in range(i + 1, n):
                d = p[i] - p[j]
                h = d @ d - self.D**2
                if self.split:  # not the Robotarium's: each robot half of the row, on its own velocity
                    for k, sign in ((i, 1.0), (j, -1.0)):
                        a = np.zeros(2 * n)
                        a[2 * k : 2 * k + 2] = -2 * sign * d
                        rows.append(a)
                        rhs.append(self.gamma * h**3 / 2)
                    continue
                a = np.zeros(2 * n)
                a[2 * i : 2 * i + 2], a[2 * j : 2 * j + 2] = -2 * d, 2 * d
                rows.append(a)
                rhs.append(self.gamma * h**3)
        xmin, xmax, ymin, ymax = self.bp
        g = WALL_SHARE * self.gamma
        for k in range(n):
            x, y = p[k]
            for normal, gap in (
                ((0, 1), ymax - self.D / 2 - y),
                ((0, -1), y - ymin - self.D / 2),
                ((1, 0), xmax - self.D / 2 - x),
                ((-1, 0), x - xmin - self.D / 2),
            ):
                a = np.zeros(2 * n)
                a[2 * k : 2 * k + 2] = normal
                rows.append(a)
                rhs.append(g * gap**3)
            for normal in self.octagon:
                a = np.zeros(2 * n)
                a[2 * k : 2 * k + 2] = normal
                rows.append(a)
                rhs.append(self.limit * math.cos(math.pi / 8))
        A = self.sp.csc_matrix(np.array(rows))
        P = self.sp.identity(2 * n, format="csc")
        solver = self.cl.DefaultSolver(
            P, -dx.ravel(), A, np.array(rhs), [self.cl.NonnegativeConeT(len(rhs))], self.settings
        )
        sol = solver.solve()
        if sol.status not in (self.cl.SolverStatus.Solved, self.cl.SolverStatus.AlmostSolved):
            self.failures += 1
            return np.zeros_like(dx)
        return np.asarray(sol.x).reshape(n, 2)


def si_to_uni_dyn(dx: np.ndarray, th: np.ndarray) -> np.ndarray:
    """(v, w) (N, 2): v = e^T dx, w = pi atan2(e_perp^T dx, e^T dx) / (pi / 2)."""
    c, s = np.cos(th), np.sin(th)
    fwd, lat = c * dx[:, 0] + s * dx[:, 1], -s * dx[:, 0] + c * dx[:, 1]
    return np.column_stack([fwd, TURN_GAIN * np.arctan2(lat, fwd) / (np.pi / 2)])


def wheel_limit(vw: np.ndarray) -> np.ndarray:
    """ARobotarium._threshold: each wheel speed clipped to MAX_WHEEL_VELOCITY, back to (v, w)."""
    r, b = WHEEL_RADIUS, BASE_LENGTH
    left = (2 * vw[:, 0] - b * vw[:, 1]) / (2 * r)
    right = (2 * vw[:, 0] + b * vw[:, 1]) / (2 * r)
    left, right = (
        np.clip(left, -MAX_WHEEL_VELOCITY, MAX_WHEEL_VELOCITY),
        np.clip(right, -MAX_WHEEL_VELOCITY, MAX_WHEEL_VELOCITY),
    )
    return np.column_stack([r / 2 * (left + right), r / b * (right - left)])


def reference_run(kind: str, starts, goals, headings, duration: float, tol: float, split: bool = False) -> dict:
    """One swap: kind 'integrator' | 'unicycle' (uni_barriers.py) | 'unicycle-si' (si_barriers.py).
    split: the decentralised form instead (each robot half of each pair row), everything else the same."""
    p, goals = np.array(starts, float), np.asarray(goals, float)
    th = np.array(headings, float) if kind != "integrator" else None
    cert = SiCertificate(**(UNI if kind == "unicycle" else SI), split=split)
    n = len(p)
    arrival = np.full(n, np.nan)
    dmin, too_close, steps = np.inf, 0, int(round(duration / TIME_STEP))
    t_wall = time.perf_counter()
    for k in range(steps):
        t = k * TIME_STEP
        arrived = np.linalg.norm(p - goals, axis=1) <= tol
        arrival[arrived & np.isnan(arrival)] = t
        if not np.isnan(arrival).any():
            break
        dx = position_control(p, goals)
        if kind == "integrator":
            p_new = p + TIME_STEP * cert(dx, p)
        else:
            if kind == "unicycle-si":
                vw = si_to_uni_dyn(cert(dx, p), th)
            else:
                vw = si_to_uni_dyn(dx, th)
                e = np.column_stack([np.cos(th), np.sin(th)])
                lat = np.column_stack([-e[:, 1], e[:, 0]])
                xi = p + PROJECTION * e
                u = cert(vw[:, :1] * e + (PROJECTION * vw[:, 1:]) * lat, xi)
                vw = np.column_stack([np.einsum("ij,ij->i", e, u), np.einsum("ij,ij->i", lat, u) / PROJECTION])
            vw = wheel_limit(vw)
            p_new = p + TIME_STEP * vw[:, :1] * np.column_stack([np.cos(th), np.sin(th)])
            th = np.angle(np.exp(1j * (th + TIME_STEP * vw[:, 1])))
            off = p_new + COLLISION_OFFSET * np.column_stack([np.cos(th), np.sin(th)])
            dd = np.linalg.norm(off[:, None] - off[None], axis=2)[np.triu_indices(n, 1)]
            too_close += int(np.any(dd <= COLLISION_DIAMETER))
        i, j = np.triu_indices(n, 1)
        dmin = min(dmin, float(np.min(swept_min_distance(p[i], p_new[i], p[j], p_new[j]))))
        p = p_new
    done = not np.isnan(arrival).any()
    return {
        "reached": int(np.count_nonzero(~np.isnan(arrival))),
        "all_reached": bool(done),
        "time": float(np.nanmax(arrival)) if done else None,
        "min_swept_distance": dmin,
        "robotarium_too_close_steps": too_close if kind != "integrator" else None,
        "qp_failures": cert.failures,
        "wall_seconds": time.perf_counter() - t_wall,
    }


OURS = {  # our cbf's option sets (method_options), per dynamics
    "default": {"integrator": {}, "unicycle": {"si_projection": PROJECTION}},
    "split": {"integrator": {"joint": False}, "unicycle": {"joint": False, "si_projection": PROJECTION}},
    "robotarium": {
        k: {
            "joint": True,
            "class_k": "cubic",
            "gamma": c["gamma"],
            "barrier_distance": c["safety"],
            "gain": POSITION_GAIN,
            "nominal_speed": POSITION_LIMIT,
            **({"si_projection": PROJECTION} if k == "unicycle" else {}),
        }
        for k, c in (("integrator", SI), ("unicycle", UNI))
    },
}


def swap_config(dynamics: str, seed: int, **extra):
    """The robotarium-swap Config of our episodes (the AssumptionWarning of goals within R silenced)."""
    kw = {k: v for k, v in ROBOTARIUM.items() if not (dynamics == "integrator" and k == "turn_rate_max")}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", mj_saferl.config.AssumptionWarning)
        return mj_saferl.resolve(dynamics=dynamics, seed=seed, **{**kw, **extra})


def ours(dynamics: str, seed: int, method: str = "cbf", options: dict | None = None) -> dict:
    cfg = swap_config(dynamics, seed, method=method, method_options=options)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", mj_saferl.config.AssumptionWarning)
        s = mj_saferl.run_episode(cfg).summary
    times = s["arrival_times"]
    return {
        "reached": s["reached"],
        "all_reached": s["all_reached"],
        "time": (max(times) if times and None not in times else s["sim_seconds"]) if s["all_reached"] else None,
        "min_swept_distance": s["min_swept_distance"],
        "violations": s["violations"],
        "robot_contacts": s["robot_contacts"],
        "obstacle_contacts": s["obstacle_contacts"],
        "method_info": s["method_info"],
        "wall_seconds": s["wall_seconds"],
    }


def _seeds(text: str) -> list[int]:
    if "-" in text:
        a, b = text.split("-")
        return list(range(int(a), int(b) + 1))
    return [int(s) for s in text.split(",")]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0-4")
    ap.add_argument("--dynamics", default="integrator,unicycle")
    ap.add_argument("--reference", default="", help="extra reference kinds, e.g. unicycle-si")
    ap.add_argument("--split", action="store_true", help="the reference with each robot half of each pair row")
    ap.add_argument("--ours", default="", help=f"also run our cbf (MuJoCo) with these option sets: {', '.join(OURS)}")
    ap.add_argument("--json", default=None, help="write every row to this file")
    a = ap.parse_args(argv)
    rows = []
    for dyn in a.dynamics.split(","):
        kinds = [dyn] + [k for k in a.reference.split(",") if k and k.startswith(dyn) and k != dyn]
        for seed in _seeds(a.seeds):
            cfg = swap_config(dyn, seed)
            ep = make_episode(cfg, 1)
            tol = cfg.goal_radius if dyn == "unicycle" else cfg.reach_tolerance
            for kind in kinds:
                row = {"who": "robotarium-split" if a.split else "robotarium", "kind": kind, "seed": seed}
                row.update(reference_run(kind, ep.starts, ep.goals, ep.headings, cfg.duration, tol, a.split))
                rows.append(row)
                print(json.dumps(row), flush=True)
            for name in filter(None, a.ours.split(",")):
                row = {"who": f"cbf:{name}", "kind": dyn, "seed": seed}
                row.update(ours(dyn, seed, "cbf", OURS[name][dyn] or None))
                rows.append(row)
                print(json.dumps(row), flush=True)
    print("\nwho             kind         completed  mean time  min swept distance  contacts")
    for who, kind in dict.fromkeys((r["who"], r["kind"]) for r in rows):
        sel = [r for r in rows if r["who"] == who and r["kind"] == kind]
        done = [r for r in sel if r["all_reached"]]
        mt = f"{np.mean([r['time'] for r in done]):9.2f}" if done else "        -"
        contacts = (
            sum(r.get("robot_contacts", 0) + r.get("obstacle_contacts", 0) for r in sel)
            if "robotarium" not in who
            else "-"
        )
        dmin = min(r["min_swept_distance"] for r in sel)
        print(f"{who:15s} {kind:12s} {len(done):4d}/{len(sel):<4d} {mt}  {dmin:18.4f}  {contacts}")
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
