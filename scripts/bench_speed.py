"""Cost of the full episode loop per physics step against mj_step alone, same scene, same process.

    .venv/bin/python scripts/bench_speed.py            # N in {10, 100, 1000, 10000}, both dynamics
    .venv/bin/python scripts/bench_speed.py --quick    # N in {10, 1000}
    .venv/bin/python scripts/bench_speed.py --robots 10 100 --repeats 5 --no-doc

For every (dynamics, N): one episode is built through ``mj_saferl.episode._simulate`` (the loop of
``mj-saferl run``: physics + controller + learning + audit + logging at the default rate); its
``wall_seconds / steps`` is the full loop per physics step. On the same Sim (same scene, state and
commands), ``mj_step`` alone is timed over as many steps. The two are measured alternately,
``--repeats`` times after a warm-up, and the medians are compared: only the ratio is meaningful on a
busy machine. With pyrvo installed, the controller step alone is compared with ORCA's ``do_step`` on
the antipodal circle. Writes docs/performance.md unless ``--no-doc``.
"""
from __future__ import annotations

import argparse
import cProfile
import io
import os
import platform
import pstats
import statistics
import sys
import time
from pathlib import Path

import mujoco
import numpy as np

import mj_saferl
from mj_saferl.episode import _simulate

ROOT = Path(__file__).resolve().parent.parent
VMAX = 1.0
STEPS = {10: 2000, 100: 500, 1000: 60, 10000: 8}   # physics steps per timed block


def episode(dyn: str, n: int, steps: int, **kw):
    # vmax: the actuators' speed limit keeps the large layouts (goal circle grown with N) physical;
    # without it the unbounded (21) drives robots tens of m/s and pairs tunnel within r at N >= 100
    cfg = mj_saferl.resolve(dynamics=dyn, robots=n, duration=steps * 0.002, stop_on_violation=False,
                            vmax=VMAX, **kw)
    t0 = time.perf_counter()
    res, sim, _ = _simulate(cfg, False, t0)
    return res.summary, sim


def time_mj_step(sim, steps: int) -> float:
    m, d = sim.model, sim.data
    t = time.perf_counter()
    mujoco.mj_step(m, d, steps)
    return (time.perf_counter() - t) / steps


def bench(dyn: str, n: int, repeats: int) -> dict:
    steps = STEPS[n]
    summary, sim = episode(dyn, n, max(2, steps // 4))         # warm-up (and the scene for mj_step)
    loop, phys = [], []
    for _ in range(repeats):
        s, sim = episode(dyn, n, steps)
        loop.append(s["wall_seconds"] / s["steps"])
        time_mj_step(sim, max(2, steps // 10))                 # warm caches
        phys.append(time_mj_step(sim, steps))
    lm, pm = statistics.median(loop), statistics.median(phys)
    return dict(dyn=dyn, n=n, loop=lm, phys=pm, ratio=lm / pm, startup=summary["startup_seconds"],
                per_robot=lm / n)


def bench_orca(n: int, repeats: int):
    """Controller step alone vs pyrvo do_step, antipodal circle, n agents; None without pyrvo."""
    try:
        import pyrvo
    except ImportError:
        return None
    from mj_saferl.basis import QuadraticBasis
    from mj_saferl.controller import SafeCriticController
    from mj_saferl.critic import CriticParams
    from mj_saferl.dynamics import INTEGRATOR
    from mj_saferl.scenario import make_episode

    cfg = mj_saferl.resolve(robots=n, scenario="antipodal")
    ep = make_episode(cfg, QuadraticBasis(2).eta)
    ctrl = SafeCriticController(INTEGRATOR, ep.goals, ep.W0, cfg.detection_radius, cfg.safety_distance,
                                CriticParams(alpha=cfg.alpha, F=cfg.F, stabiliser=cfg.stabiliser,
                                             stabiliser_margin=cfg.stabiliser_margin))
    z = ep.starts.copy()
    active = np.ones(n, dtype=bool)
    # RVO2(timeStep, neighborDist, maxNeighbors, timeHorizon, timeHorizonObst, radius, maxSpeed)
    sim = pyrvo.RVOSimulator(cfg.timestep, cfg.detection_radius, 10, 1.0, 1.0, cfg.safety_distance / 2, 1.0)
    for p in ep.starts:
        sim.add_agent((float(p[0]), float(p[1])))
    for i, g in enumerate(ep.goals):
        v = g - ep.starts[i]
        v = v / max(1.0, float(np.linalg.norm(v)))
        sim.set_agent_pref_velocity(i, (float(v[0]), float(v[1])))
    k = 200 if n <= 100 else 30
    ours, orca = [], []
    for _ in range(repeats):
        t = time.perf_counter()
        for _ in range(k):
            u = ctrl.step(z, active, cfg.timestep)
            speed = np.linalg.norm(u, axis=1, keepdims=True)   # integrate at the agents' speed limit, as ORCA's
            z = z + cfg.timestep * u * np.minimum(1.0, VMAX / np.maximum(speed, 1e-12))
        ours.append((time.perf_counter() - t) / k)
        t = time.perf_counter()
        for _ in range(k):
            sim.do_step()
        orca.append((time.perf_counter() - t) / k)
    return statistics.median(ours), statistics.median(orca)


def profile(dyn: str, n: int, steps: int) -> str:
    pr = cProfile.Profile()
    pr.enable()
    episode(dyn, n, steps)
    pr.disable()
    out = io.StringIO()
    pstats.Stats(pr, stream=out).sort_stats("tottime").print_stats(14)
    lines = [ln for ln in out.getvalue().splitlines() if ln.strip()]
    start = next(i for i, ln in enumerate(lines) if ln.lstrip().startswith("ncalls"))
    return "\n".join(lines[start:]).replace(str(ROOT) + "/", "").replace(sys.prefix + "/", "")


def machine() -> str:
    cpu = "unknown CPU"
    try:
        for ln in Path("/proc/cpuinfo").read_text().splitlines():
            if ln.startswith("model name"):
                cpu = ln.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return (f"{cpu}, {os.cpu_count()} cores, {platform.system()} {platform.release()}, Python "
            f"{platform.python_version()}, numpy {np.__version__}, MuJoCo {mujoco.__version__}")


NOTES = """## What the fast path is

- State reads through strided views of qpos/qvel (one copy instead of a fancy-index gather).
- Potential (10) scatter-add by np.bincount in np.add.at's order (bit for bit the same sums).
- Audit above 256 robots: one KD-tree radius query bounded by the running minimum distance + the step's
  reach, instead of a nearest-neighbour query plus a radius query every physics step (same minima and
  violation counts as the all-pairs check).
- Logs preallocated at their final size; weights, controls and errors stored as float32.
- Scene text generated by repeating one serialised robot (0.35 s for 10,000 robots); the remaining
  startup is MuJoCo's XML parser, which grows faster than linearly in the number of bodies (0.3 s at 2500,
  1.7 s at 5000, 7 s at 10,000 robots; compile itself < 1 s).

## What stands in the way

- Unicycles at large N: the body-frame drive is a pair of `<velocity>` actuators with a site
  transmission, and MuJoCo builds a dense 3 x nv site Jacobian per such actuator: mj_step itself
  grows as O(N^2) (about 20 ms for 1000 unicycles) and the 10,000-unicycle scene does not allocate.
  Driving world-frame x/y servos aimed along the heading from Python before every physics step gives
  the same force (h h^T + l l^T = I) at the integrator's cost; it was tried and measured (~0.4 ms at
  N = 1000) but not adopted, since the model file would then no longer be a unicycle on its own.
- MuJoCo's default memory arena for 10,000 robots (~16 GiB virtual) dominates peak RSS; an explicit
  `<size memory=...>` scaled with N is the next step.

At N=10 the physics step costs a few µs, while every numpy call costs ~1 µs of dispatch; Algorithm 1 in
numpy is ~60 small array operations per control step (critic (22)-(23), stabiliser, (10), (21), audit,
finite checks), so the loop stays tens of times dearer than mj_step. Reaching the 2x target needs the
per-step work fused into one compiled kernel (e.g. numba), not yet done.
"""

TARGETS = {("integrator", 10): 2.0, ("unicycle", 10): 2.5, ("integrator", 1000): 1.5, ("unicycle", 1000): 1.5}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="N in {10, 1000} only")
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
    print(hdr)
    for dyn in a.dynamics:
        for n in ns:
            try:
                r = bench(dyn, n, a.repeats if n < 10000 else min(a.repeats, 3))
            except Exception as exc:  # e.g. MuJoCo cannot allocate the scene: report it as a row
                line = f"| {dyn} | {n} | - | - | - | fails: {' '.join(str(exc).split())[:120]} | - | - |"
                table.append(line)
                print(line, flush=True)
                continue
            rows.append(r)
            tgt = TARGETS.get((dyn, n))
            line = (f"| {dyn} | {n} | {r['phys'] * 1e6:.1f} µs | {r['loop'] * 1e6:.1f} µs | {r['ratio']:.2f} | "
                    f"{'≤ %.1f' % tgt if tgt else ''}{(' met' if r['ratio'] <= tgt else ' NOT met') if tgt else ''} | "
                    f"{r['per_robot'] * 1e6:.2f} µs | {r['startup']:.2f} |")
            table.append(line)
            print(line, flush=True)
    scale = []
    for dyn in a.dynamics:
        by = {r["n"]: r for r in rows if r["dyn"] == dyn}
        if 1000 in by and 10000 in by:
            q = by[10000]["per_robot"] / by[1000]["per_robot"]
            scale.append(f"- {dyn}: full-loop cost per robot at N=10,000 ÷ N=1000 = {q:.2f} (target ≤ 1.3: "
                         f"{'met' if q <= 1.3 else 'NOT met'})")
    print("\n".join(scale))
    orca = []
    if not a.no_orca:
        for n in (100, 1000):
            res = bench_orca(n, a.repeats)
            if res is None:
                orca.append("- pyrvo is not installed (`pip install pyrvo`): ORCA comparison skipped")
                break
            ours, theirs = res
            orca.append(f"- N={n} antipodal: controller step {ours * 1e6:.1f} µs, ORCA do_step {theirs * 1e6:.1f} µs, "
                        f"ratio {ours / theirs:.2f} (target ≤ 1: {'met' if ours <= theirs else 'NOT met'})")
    print("\n".join(orca))
    if a.no_doc:
        return
    prof = profile("integrator", 1000 if 1000 in ns else ns[-1], 60)
    prof10 = profile("integrator", 10, 2000)
    doc = ROOT / "docs" / "performance.md"
    doc.write_text(f"""# Performance

Machine: {machine()}. Measured while other jobs ran on the machine, so absolute times are noisy;
every ratio compares two timings taken alternately in one process (median of {a.repeats} repeats).

Command: `{cmd}` (`make bench` runs it, then the rendering benchmark).

Full loop = what `mj_saferl.episode._simulate` does per physics step at the default configuration
(control every physics step, audit every step, log every 0.01 s / 0.02 s), with a 1 m/s speed limit
(`vmax = 1`) so that the large layouts stay physical: physics + controller +
learning + audit + logging, from `wall_seconds / steps`. mj_step alone = `mujoco.mj_step` on the
same Sim right after the episode. Startup (scene build + compile) is reported separately.

{chr(10).join(table)}

{chr(10).join(scale)}

Controller step alone against ORCA (pyrvo, C++ RVO2):

{chr(10).join(orca) if orca else '- skipped'}

## Where the time goes

Integrator, N=10, {2000} physics steps (cProfile, sorted by own time):

```
{prof10}
```

Integrator, N={1000 if 1000 in ns else ns[-1]}, 60 physics steps:

```
{prof}
```

{NOTES}""")
    print(f"wrote {doc}")


if __name__ == "__main__":
    main()
