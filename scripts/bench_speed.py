"""Cost of the full episode loop per physics step against mj_step alone, same scene, same process.

    .venv/bin/python scripts/bench_speed.py            # N in {10, 100, 1000, 10000}, both dynamics; writes docs
    .venv/bin/python scripts/bench_speed.py --quick    # N in {10, 1000}, no 10,000-robot memory run
    .venv/bin/python scripts/bench_speed.py --robots 10 100 --repeats 5 --no-doc

For every (dynamics, N): one episode is built through ``mj_saferl.experiments.episode._simulate`` (the loop of
``mj-saferl run``: physics + controller + learning + audit + logging at the default rate, all in the
compiled kernel); its ``wall_seconds / steps`` is the full loop per physics step. On the same Sim (same
scene, state and commands) ``mj_step`` alone is timed over as many steps (``mujoco.mj_step(m, d, n)``,
MuJoCo's own C loop). The two are measured alternately, ``--repeats`` times after a warm-up, and the
medians compared: only the ratio is meaningful on a busy machine. Also: the controller step alone
against ORCA's ``do_step`` (pyrvo) on the antipodal circle, where the kernel's time goes (each part
timed in a compiled loop on the episode's final state), the whole ``mj-saferl run`` process (wall,
startup, peak RSS) and a 10,000-robot 20 s episode's peak RSS. Writes docs/performance.md unless
``--no-doc``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import mujoco
import numba as nb
import numpy as np

import mj_saferl
import mj_saferl.scenarios
from mj_saferl.config import PAPER_CONTROLLER
from mj_saferl.core import kernel
from mj_saferl.core.jit import entry_point
from mj_saferl.experiments.episode import _simulate

ROOT = Path(__file__).resolve().parent.parent
OTHER_SCRIPTS = "<!-- below: sections written by other scripts (bench_env.py, ...); bench_speed.py keeps them -->"
VMAX = 1.0
STEPS = {10: 4000, 100: 2000, 1000: 1000, 10000: 100}  # physics steps per timed block (amortises first touches)
TARGETS = {("integrator", 10): 2.0, ("unicycle", 10): 2.5, ("integrator", 1000): 1.5, ("unicycle", 1000): 1.5}


def episode(dyn: str, n: int, steps: int, **kw):
    # vmax: the actuators' speed limit keeps the large layouts (goal circle grown with N) physical;
    # without it the unbounded (21) drives robots tens of m/s and pairs tunnel within r at N >= 100
    cfg = mj_saferl.resolve(
        dynamics=dyn, robots=n, duration=steps * 0.002, stop_on_violation=False, vmax=VMAX, **{"method": "critic", **kw}
    )  # the critic (21)/(23) at the speed limit (the default is critic-sat with the guard)
    res, sim, _ = _simulate(cfg, False, time.perf_counter())
    return res.summary, sim


def time_mj_step(sim, steps: int) -> float:
    t = time.perf_counter()
    mujoco.mj_step(sim.model, sim.data, steps)
    return (time.perf_counter() - t) / steps


def bench(dyn: str, n: int, repeats: int) -> dict:
    steps = STEPS[n]
    summary, sim = episode(dyn, n, max(2, steps // 4))  # warm-up (and the scene for mj_step)
    loop, phys = [], []
    for _ in range(repeats):
        s, sim = episode(dyn, n, steps)
        loop.append(s["wall_seconds"] / s["steps"])
        time_mj_step(sim, max(2, steps // 10))  # warm caches
        phys.append(time_mj_step(sim, steps))
    lm, pm = statistics.median(loop), statistics.median(phys)
    # the ratio of each repeat's two timings, taken back to back, then their median: steadier on a shared
    # machine than the ratio of the two medians (a burst of other work hits one repeat's pair together)
    ratio = statistics.median(a / b for a, b in zip(loop, phys))
    return dict(
        dyn=dyn, n=n, loop=lm, phys=pm, ratio=ratio, startup=summary["startup_seconds"], per_robot=lm / n, sim=sim
    )


# -- where the time goes: each part of one physics step, in a compiled loop --------------------


@nb.njit
def _t_scan(reps, p, active, radius, dense, ws):
    c = 0
    for _ in range(reps):
        w, cnt = kernel.pairs_within(p, active, radius, dense, ws)
        c += cnt
    return c


@nb.njit
def _t_audit(reps, path, active, P, C, ws, dense, nl):
    c = 0
    for k in range(reps):  # consecutive steps of path (K, N, 2), as the loop audits them
        a = k % (path.shape[0] - 1)
        nbad, (w, cnt), nl = kernel.audit_step(path[a], path[a + 1], active, 0.0, P.r, P.R, C, ws, dense, nl)
        c += cnt
    return c


@nb.njit
def _t_critic(reps, P, st, C, pi, pj, pd, cnt, cs):
    W0 = st.W.copy()
    for _ in range(reps):
        st.W[:] = W0
        kernel._critic_pairs(P, st, C, pi, pj, pd, cnt, cs, np.empty(st.W.shape), np.empty((st.p.shape[0], 6)))
    return st.u[0, 0]


@nb.njit
def _t_io(reps, P, M, p, th, u, cs):
    for _ in range(reps):
        kernel._read(M.qpos, M.qx, M.qy, M.qth, P.has_heading, p, th, cs)
        kernel.limit(P, u)
        kernel.write_ctrl(M.ctrl, M.act, u, cs, P.drive_unicycle)
    return p[0, 0]


def breakdown(dyn: str, n: int) -> list[tuple[str, float]]:
    """µs per physics step of each part of the kernel (mj_step aside), on the state at the end of a short episode."""
    _, sim = episode(dyn, n, STEPS[n])
    cfg = mj_saferl.resolve(dynamics=dyn, robots=n, vmax=VMAX, method="critic")  # the critic's alpha, F, ...
    M = kernel.MjViews(**sim.kernel_arrays())
    nn = 4 if dyn == "unicycle" else 2
    P = kernel.params(
        model=kernel.INTEGRATOR if nn == 2 else kernel.UNICYCLE,
        R=cfg.detection_radius,
        r=cfg.safety_distance,
        alpha=cfg.alpha,
        F=cfg.F,
        stabiliser=True,
        margin=cfg.stabiliser_margin,
        switch_applied=True,
        heading_fixed=False,
        learn=True,
        dt=cfg.control_period,
        vmax=VMAX,
        wmax=4.0,
        drive_unicycle=dyn == "unicycle",
    )
    p, th = np.zeros((n, 2)), np.zeros(n)
    cs = np.zeros((n, 2))
    kernel._read(M.qpos, M.qx, M.qy, M.qth, P.has_heading, p, th, cs)
    active = np.ones(n, dtype=bool)
    dense = n <= kernel.DENSE_MAX
    reach = 2 * VMAX * cfg.timestep
    # a path of physics steps at the speed limit, each robot straight in a direction of its own
    ang = np.random.default_rng(0).uniform(0, 2 * np.pi, n)
    vel = VMAX * cfg.timestep * np.column_stack((np.cos(ang), np.sin(ang)))
    path = p[None] + np.arange(1001)[:, None, None] * vel[None]
    ws = kernel.workspace(n)
    reps = max(20, 20000 // n)
    radius = np.inf if dense else cfg.detection_radius + reach

    def per(fn, *a):
        fn(1, *a)
        t = time.perf_counter()
        fn(reps, *a)
        return (time.perf_counter() - t) / reps * 1e6

    C = kernel.counters()
    scan = per(_t_scan, p, active, radius, dense, ws)
    audit = per(_t_audit, path, active, P, C, ws, dense, kernel.neighbour_list(n))
    (_, pi, pj, pd), cnt = kernel.pairs_within(p, active, radius, dense, ws)
    W = np.random.default_rng(1).normal(0, 0.1, (n, 3 if nn == 2 else 10))
    goals = mj_saferl.scenarios.goal_positions(cfg)
    st = kernel.robot_state(goals=goals, W=W, active=active, p=p, th=th)
    critic = per(_t_critic, P, st, C, pi, pj, pd, cnt, cs)
    io = per(_t_io, P, M, p.copy(), th.copy(), st.u, cs)
    where = "all pairs" if dense else f"neighbour list; one grid scan alone {scan:.2f} µs"
    return [
        (f"audit: candidate pairs ({where}) and swept distances", audit),
        ("Algorithm 1: potential (10), (22)-(23), (21)", critic),
        ("state read, limits, actuator write", io),
    ]


# -- controller step against ORCA ----------------------------------------------------------


@nb.njit
def _advance(p, u, dt, vmax):
    """Integrate the commands at the agents' speed limit, as RVO2 does for its agents."""
    for i in range(p.shape[0]):
        s = np.sqrt(u[i, 0] ** 2 + u[i, 1] ** 2)
        f = min(1.0, vmax / max(s, 1e-12))
        p[i, 0] += dt * f * u[i, 0]
        p[i, 1] += dt * f * u[i, 1]


def bench_orca(n: int, repeats: int):
    """Controller step alone (kernel.critic_step called from Python, as do_step is) vs pyrvo do_step,
    antipodal circle, n agents; None without pyrvo."""
    try:
        import pyrvo
    except ImportError:
        return None
    from mj_saferl.scenarios import make_episode

    cfg = mj_saferl.resolve(robots=n, scenario="antipodal", **PAPER_CONTROLLER)  # the critic's alpha, F, ...
    ep = make_episode(cfg, 3)
    p = np.ascontiguousarray(ep.starts, dtype=float)
    active = np.ones(n, dtype=bool)
    P = kernel.params(
        model=kernel.INTEGRATOR,
        R=cfg.detection_radius,
        r=cfg.safety_distance,
        alpha=cfg.alpha,
        F=cfg.F,
        stabiliser=cfg.stabiliser,
        margin=cfg.stabiliser_margin,
        switch_applied=True,
        heading_fixed=False,
        learn=True,
        dt=cfg.timestep,
    )
    st = kernel.robot_state(goals=ep.goals, W=ep.W0.copy(), active=active, p=p)
    u = st.u
    C = kernel.counters()
    ws = kernel.workspace(n)
    # RVO2(timeStep, neighborDist, maxNeighbors, timeHorizon, timeHorizonObst, radius, maxSpeed)
    sim = pyrvo.RVOSimulator(cfg.timestep, cfg.detection_radius, 10, 1.0, 1.0, cfg.safety_distance / 2, VMAX)
    for q in ep.starts:
        sim.add_agent((float(q[0]), float(q[1])))
    for i, g in enumerate(ep.goals):
        v = g - ep.starts[i]
        v = VMAX * v / max(1e-9, float(np.linalg.norm(v)))
        sim.set_agent_pref_velocity(i, (float(v[0]), float(v[1])))
    k = 400 if n <= 100 else 100
    # the compiled functions without numba's per-call type dispatch (mj_saferl.core.jit.entry_point), as a
    # Python user stepping the controller every step would call them
    step = entry_point(kernel.critic_step, P, st, C, ws)
    advance = entry_point(_advance, p, u, cfg.timestep, VMAX)
    ours, orca = [], []
    for _ in range(repeats + 1):
        t = time.perf_counter()
        for _ in range(k):
            step(P, st, C, ws)
            advance(p, u, cfg.timestep, VMAX)
        ours.append((time.perf_counter() - t) / k)
        t = time.perf_counter()
        for _ in range(k):
            sim.do_step()
        orca.append((time.perf_counter() - t) / k)
    return statistics.median(ours[1:]), statistics.median(orca[1:])


# -- whole processes -----------------------------------------------------------------------

HWM = """
import sys
def hwm():   # peak RSS of this process image (VmHWM; ru_maxrss would count the forked parent's pages)
    for ln in open("/proc/self/status"):
        if ln.startswith("VmHWM:"):
            return int(ln.split()[1]) / 1024
"""


def whole_run() -> str:
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", "import mj_saferl.experiments.episode, mj_saferl.sim"], check=True)
        imp = time.perf_counter() - t0
        code = (
            HWM + f"from mj_saferl.cli import main\nrc = main(['run', '--out', {d + '/a'!r}, '--no-figures', "
            "'--no-progress'])\nprint('HWM', hwm())"
        )
        t = time.perf_counter()
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
        wall = time.perf_counter() - t
        rss = float(out.stdout.split("HWM")[-1])
        s = json.loads(Path(f"{d}/a/summary.json").read_text())
    return (
        f"`mj-saferl run --no-figures` (default integrator, 20 s simulated, no video): {wall:.2f} s wall, of which "
        f"the stepping loop {s['wall_seconds']:.2f} s and the model build {s['startup_seconds']:.3f} s; importing "
        f"the package (numba's compiled cache included) {imp:.2f} s in a fresh interpreter; the rest is "
        f"interpreter start, imports and writing the run directory. Peak RSS {rss:.0f} MiB."
    )


RSS10K = (
    HWM
    + """
import json, mj_saferl
# stop_on_violation=False: the controller alone's known discrete-time violations (docs/safety.md) are counted
# and the episode runs its 20 s, so that the memory figure is the whole episode's
cfg = mj_saferl.resolve(dynamics=sys.argv[1], robots=10000, duration=20.0, vmax=1.0, start_separation=5.0, method="critic",
                        turn_rate_max=4.0 if sys.argv[1] == "unicycle" else None, stop_on_violation=False)
s = mj_saferl.run_episode(cfg, progress=False).summary
keys = ("startup_seconds", "wall_seconds", "steps", "collision_free", "min_distance", "violations")
out = {k: s[k] for k in keys}
print(json.dumps({**out, "hwm": hwm()}))
"""
)


def rss_10k(dyn: str) -> str:
    t = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", RSS10K, dyn], capture_output=True, text=True)
    wall = time.perf_counter() - t
    if out.returncode != 0:
        return f"- {dyn}: failed: {out.stderr.strip().splitlines()[-1]}"
    s = json.loads(out.stdout.strip().splitlines()[-1])
    rss = s["hwm"]
    return (
        f"- {dyn}: peak RSS {rss:.0f} MiB (target ≤ 2048 MiB: {'met' if rss <= 2048 else 'NOT met'}); "
        f"{wall:.0f} s wall, of which model build {s['startup_seconds']:.1f} s and {s['steps']} physics steps "
        f"{s['wall_seconds']:.0f} s; collision-free {s['collision_free']} (pair-step violations "
        f"{s['violations']}, closest approach {s['min_distance']:.4f} m)"
    )


def machine() -> str:
    cpu = "unknown CPU"
    try:
        for ln in Path("/proc/cpuinfo").read_text().splitlines():
            if ln.startswith("model name"):
                cpu = ln.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return (
        f"{cpu}, {os.cpu_count()} cores, {platform.system()} {platform.release()}, Python "
        f"{platform.python_version()}, numpy {np.__version__}, numba {nb.__version__}, MuJoCo {mujoco.__version__}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="N in {10, 1000} only, no 10,000-robot memory run")
    ap.add_argument("--robots", type=int, nargs="+", choices=sorted(STEPS))
    ap.add_argument("--dynamics", nargs="+", default=["integrator", "unicycle"])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--no-doc", action="store_true", help="do not write docs/performance.md")
    ap.add_argument("--no-orca", action="store_true")
    a = ap.parse_args()
    ns = a.robots or ([10, 1000] if a.quick else [10, 100, 1000, 10000])
    cmd = "python scripts/bench_speed.py " + " ".join(sys.argv[1:])
    rows = []
    hdr = "| dynamics | N | mj_step alone | full loop / physics step | ratio | target | per robot | startup s |"
    table = [hdr, "|---|---|---|---|---|---|---|---|"]
    print(hdr, flush=True)
    for dyn in a.dynamics:
        for n in ns:
            r = bench(dyn, n, a.repeats if n < 10000 else min(a.repeats, 2))
            rows.append(r)
            tgt = TARGETS.get((dyn, n))
            line = (
                f"| {dyn} | {n} | {r['phys'] * 1e6:.1f} µs | {r['loop'] * 1e6:.1f} µs | {r['ratio']:.2f} | "
                f"{'≤ %.1f' % tgt if tgt else ''}{(' met' if r['ratio'] <= tgt else ' NOT met') if tgt else ''} | "
                f"{r['per_robot'] * 1e6:.3f} µs | {r['startup']:.2f} |"
            )
            table.append(line)
            print(line, flush=True)
    scale = []
    for dyn in a.dynamics:
        by = {r["n"]: r for r in rows if r["dyn"] == dyn}
        if 1000 in by and 10000 in by:
            q = by[10000]["per_robot"] / by[1000]["per_robot"]
            scale.append(
                f"- {dyn}: full-loop cost per robot at N=10,000 ÷ N=1000 = {q:.2f} (target ≤ 1.3: "
                f"{'met' if q <= 1.3 else 'NOT met'}); mj_step alone per robot "
                f"{by[10000]['phys'] / 10000 * 1e9:.0f} ns vs {by[1000]['phys'] / 1000 * 1e9:.0f} ns"
            )
    print("\n".join(scale), flush=True)
    orca = []
    if not a.no_orca:
        for n in (100, 1000):
            res = bench_orca(n, a.repeats)
            if res is None:
                orca.append("- pyrvo is not installed (`pip install 'mj-saferl[baselines]'`): ORCA comparison skipped")
                break
            ours, theirs = res
            orca.append(
                f"- N={n} antipodal: controller step {ours * 1e6:.1f} µs, ORCA do_step {theirs * 1e6:.1f} µs, "
                f"ratio {ours / theirs:.2f} (target ≤ 1: {'met' if ours <= theirs else 'NOT met'})"
            )
    print("\n".join(orca), flush=True)
    prof = []
    for dyn, n in (("integrator", 10), ("integrator", 1000), ("unicycle", 1000)):
        if n in ns and dyn in a.dynamics:
            row = next(r for r in rows if r["dyn"] == dyn and r["n"] == n)
            full = row["loop"] * 1e6
            parts = [("mj_step (the table's, timed alongside the loop)", row["phys"] * 1e6)] + breakdown(dyn, n)
            prof.append(f"{dyn}, N={n} (µs per physics step; full loop {full:.1f} µs in the table above):\n")
            prof.append("| part | µs |\n|---|---|")
            prof += [f"| {name} | {v:.2f} |" for name, v in parts]
            prof.append(
                f"| rest (log rows every 5th step, finite checks, contact sensor, loop) | "
                f"{full - sum(v for _, v in parts):.2f} |\n"
            )
    print("\n".join(prof), flush=True)
    if a.no_doc:
        return
    process = whole_run()
    print(process, flush=True)
    big = [] if a.quick else [rss_10k(d) for d in a.dynamics]
    print("\n".join(big), flush=True)
    doc = ROOT / "docs" / "performance.md"
    old = doc.read_text() if doc.is_file() else ""
    kept = old[old.index(OTHER_SCRIPTS) :] if OTHER_SCRIPTS in old else ""  # sections other scripts maintain
    doc.write_text(
        f"""# Performance

Machine: {machine()}. Absolute times are noisy on this shared machine; every ratio compares two timings
taken alternately in one process; a ratio is the median over {a.repeats} repeats (2 at N = 10,000) of the ratio of
each repeat's two back-to-back timings.

Command: `{cmd}` (`make bench` runs it, then the rendering benchmark).

Full loop = what `mj_saferl.experiments.episode._simulate` does per physics step at the default configuration
(control every physics step, audit every step, log every 0.01 s / 0.02 s), with a 1 m/s speed limit
(`vmax = 1`) so that the large layouts stay physical: physics + Algorithm 1 (neighbours, (10), (22)-(23),
(21)) + audit + logging, from `wall_seconds / steps`. mj_step alone = `mujoco.mj_step(m, d, n)` (MuJoCo's
own C loop) on the same Sim right after the episode. Startup (scene build + compile) is reported separately.

{chr(10).join(table)}

{chr(10).join(scale)}

Controller step alone against ORCA (pyrvo 0.4, C++ RVO2; both called once per step from Python; ours =
`kernel.critic_step` — neighbours inside R, (10), (23), (21) for every robot — plus integrating the commands
at the agents' speed limit, as `do_step` does; both of ours through `mj_saferl.core.jit.entry_point`, which
skips numba's per-call type dispatch of critic_step's four structs, ~20 µs, more than its work at N = 100):

{chr(10).join(orca) if orca else '- skipped'}

Whole process: {process}

10,000 robots, 20 s simulated (the paper layout with starts ≥ 5 m apart, vmax = 1 m/s, the controller alone:
its known discrete-time violations at this size — docs/safety.md — are counted, not stopped at
(stop_on_violation off), so the memory figure covers the whole episode; logs at the default rate; peak RSS =
the child's VmHWM):

{chr(10).join(big) if big else '- skipped (--quick)'}

## Where the time goes

Each part of one physics step timed in its own compiled loop on the state at the end of a short episode
(`breakdown()` in the script); "rest" is the full loop minus the parts.

{chr(10).join(prof)}

## How

- One compiled loop (`mj_saferl/kernel.py`, numba): state read from the `qpos` view, Algorithm 1 for every
  robot, the actuator writes, MuJoCo's C `mj_step` called through ctypes on the bindings' own
  mjModel/mjData, the contact sensor, the audit and the log rows; Python sees the episode only every
  2000 control steps (progress bar) or, for Python controllers (ORCA, CBF, the guard), once per control step.
- The critic per robot is a handful of scalar expressions of the quadratic basis (14) written out per model
  (`terms_integrator`, `terms_unicycle`): a generic version over index arrays cost ~175 ns per robot, the
  scalar one ~15 ns.
- The candidate pairs at radius R + reach serve the audit of a physics step and the next control step's
  neighbour sets; all pairs up to 64 robots. Above, they come from a Verlet list (`kernel.listed_pairs`):
  the pairs within {1 + kernel.VERLET_SKIN:g} x that radius, found by a cell grid (counting sort, each robot against its own
  cell and the four cells ahead) and kept until a robot has moved far enough since to bring a pair from
  outside the list within the radius (at 1 m/s, every ~20 physics steps); every other step only filters
  the list by distance.
- `error_model="numpy"` (`mj_saferl/core/jit.py`): besides giving inf/nan for a division by zero (which
  the finite checks report), it lets numba prune the reference counting in the per-robot loops (perf:
  NRT_incref/NRT_decref were 3.7 % of the unicycle N = 1000 loop, now under 1 %).
- The unicycle's heading cos/sin are computed once per physics step when the state is read, for the
  critic, the log and the actuator write (they were computed twice).
- The unicycle drives world-frame x/y velocity servos aimed along its heading before every physics step
  (MuJoCo's site transmission made mj_step O(N²): 20 ms for 1000 unicycles, no allocation at 10,000).
- MuJoCo's arena is sized with N (`<size memory>`: 64 MiB + 5 bytes per geom pair, the broad phase's
  need); its default grows with nv² and reached 4.7 GB at 10,000 robots. The Assumption-2.4 check uses a
  KD-tree (it was an N×N matrix).

## What stands in the way

- Startup at N = 10,000 is MuJoCo's XML parser, which grows faster than linearly in the number of bodies
  (the generated text itself takes 0.3 s). Building the scene through `MjSpec` was measured and is no
  better (17 s for 10,000 bodies added one by one), nor is `<replicate>` (40 s for 2,500).
- mj_step itself costs more per robot at 10,000 than at 1000 (cache), which the per-robot ratio includes.

"""
        + kept
    )
    print(f"wrote {doc}")


if __name__ == "__main__":
    main()
