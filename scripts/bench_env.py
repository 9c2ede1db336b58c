"""Env step cost against the kernel's own loop, per control step, same scene and config.

    .venv/bin/python scripts/bench_env.py                 # N in {10, 1000}, integrator and unicycle
    .venv/bin/python scripts/bench_env.py --robots 10 --dynamics integrator --repeats 5

For every (dynamics, N): the episode of ``mj-saferl run`` (the critic in the compiled kernel, vmax = 1 m/s,
control period = physics step = 2 ms) gives the kernel loop's ``wall_seconds / control_steps``; then
:func:`mj_saferl.envs.parallel_env` on the same config is stepped with uniformly random actions, once through
PettingZoo's dict API (``env.step({agent: action})``, the actions' dicts built before the clock starts) and
once through the batched array form (``env.step_arrays(u)``, u (N, 2)). Each is measured ``--repeats`` times
alternately and the medians printed; the ratio env / kernel is the figure (targets: <= 2 at N = 10,
<= 1.3 at N = 1000). Prints a markdown table for docs/performance.md.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

import mj_saferl
from mj_saferl import envs
from mj_saferl.experiments.episode import run_episode

sys.path.insert(0, str(Path(__file__).resolve().parent))  # bench_speed's marker for docs/performance.md
STEPS = {10: 2000, 100: 500, 1000: 100}
TARGETS = {10: 2.0, 1000: 1.3}


def kernel_step(dyn: str, n: int, steps: int) -> float:
    cfg = mj_saferl.resolve(
        dynamics=dyn,
        robots=n,
        duration=steps * 0.002,
        vmax=1.0,
        stop_on_violation=False,
        **({"turn_rate_max": 4.0} if dyn == "unicycle" else {}),
    )
    s = run_episode(cfg, progress=False).summary
    return s["wall_seconds"] / s["control_steps"]


def env_step(env, steps: int, batched: bool, seed: int) -> float:
    rng = np.random.default_rng(seed)
    lo = env.core.action_low
    U = rng.uniform(lo, -lo, size=(steps, env.core.N, 2)).astype(np.float32)
    env.reset(seed=0)
    if batched:
        t = time.perf_counter()
        for k in range(steps):
            env.step_arrays(U[k])
        return (time.perf_counter() - t) / steps
    names = env.possible_agents
    acts = [{a: U[k, i] for i, a in enumerate(names)} for k in range(steps)]
    t = time.perf_counter()
    for k in range(steps):
        env.step(acts[k])
    return (time.perf_counter() - t) / steps


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--robots", type=int, nargs="+", default=[10, 1000])
    ap.add_argument("--dynamics", nargs="+", default=["integrator", "unicycle"])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--doc", action="store_true", help="write the table into docs/performance.md")
    args = ap.parse_args(argv)
    rows = []
    for dyn in args.dynamics:
        for n in args.robots:
            steps = STEPS.get(n, 200)
            env = envs.parallel_env(dynamics=dyn, robots=n, duration=steps * 0.002)
            kernel_step(dyn, n, 10)  # compile / warm up
            env_step(env, 10, True, 0)
            env_step(env, 10, False, 0)
            k, d, b = [], [], []
            for r in range(args.repeats):
                k.append(kernel_step(dyn, n, steps))
                d.append(env_step(env, steps, False, r))
                b.append(env_step(env, steps, True, r))
            k, d, b = statistics.median(k), statistics.median(d), statistics.median(b)
            tgt = TARGETS.get(n)
            rows.append((dyn, n, k, d, b, tgt))
            print(
                f"{dyn} N={n}: kernel {k * 1e6:.1f} us/step, env dict {d * 1e6:.1f} us ({1 / d:.0f} steps/s, "
                f"{d / k:.2f}x), env arrays {b * 1e6:.1f} us ({1 / b:.0f} steps/s, {b / k:.2f}x)",
                flush=True,
            )
    lines = [
        "| dynamics | N | kernel loop / control step | env.step (dicts) | steps/s | ratio | env.step_arrays "
        "| steps/s | ratio | target |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for dyn, n, k, d, b, tgt in rows:
        t = (
            ""
            if tgt is None
            else f"≤ {tgt:g}: dicts {'met' if d / k <= tgt else 'not met'}, arrays "
            f"{'met' if b / k <= tgt else 'not met'}"
        )
        lines.append(
            f"| {dyn} | {n} | {k * 1e6:.1f} µs | {d * 1e6:.1f} µs | {1 / d:.0f} | {d / k:.2f} "
            f"| {b * 1e6:.1f} µs | {1 / b:.0f} | {b / k:.2f} | {t} |"
        )
    table = "\n".join(lines)
    print("\n" + table)
    if args.doc:
        write_block(DOC, "bench_env", ENV_SECTION.format(table=table, repeats=args.repeats))
        print(f"wrote {DOC}")


DOC = Path(__file__).resolve().parent.parent / "docs" / "performance.md"
ENV_SECTION = """## Environment step (mj_saferl.envs)

Command: `python scripts/bench_env.py --repeats {repeats} --doc`. Per control period (2 ms, one physics step):
the kernel's own loop (`mj-saferl run`, the critic in the compiled kernel, vmax = 1 m/s: `wall_seconds /
control_steps`) against `parallel_env(...)` on the same Config stepped with uniformly random actions, through
PettingZoo's dict API and through `env.step_arrays(u)` (u (N, 2) in, arrays out); medians of {repeats} alternating
repeats.

{table}

What is compared: both sides step the same scene once per control period with the same physics, audit of every
pair (centre and swept distance), contact sensor and log rows; the kernel's loop also runs Algorithm 1 for every
robot (the env's random actions do not: that is the user's policy), the env also builds the observation (K
nearest neighbours), the reward, the cost and the API's return values. Random actions also make contacts the
critic avoids, which makes mj_step dearer on the env's side. So the ratio is the env's overhead around the same
physics at N = 10, where the fixed cost per call dominates, and at N = 1000 the array form is cheaper than the
loop because the critic's work is absent.

How an env step runs: one compiled call (`envs.core._env_step`: the commands, `kernel.run` for one control step in
its external mode, arrivals, observation, reward, cost, ends) on a numba StructRef that holds every array and group
the step touches, so a call unboxes one pointer instead of ~50 arrays and MuJoCo's ctypes `mj_step` (~15 µs
per call at any N before); the guard and Python methods take the same pieces with Python between them (a test
checks both paths give identical results). The dict API then costs ~1–4 µs per agent per step in Python (five
dicts of N entries and N info dicts; at N = 1000 the info dicts alone take ~4 ms), which is why the dict rows stay
above the targets.

Before the one-call step (five compiled calls through numba's entry points plus the API's Python; measured
2026-12-16 the same way, load average 7–9): integrator N = 10 6.77 (arrays) / 11.24 (dicts), N = 1000 0.93 / 3.11;
unicycle N = 10 5.16 / 8.84, N = 1000 0.78 / 1.98.
"""


def write_block(path: Path, name: str, text: str) -> None:
    """Replace (or append) the block between <!-- name --> and <!-- /name --> of a markdown file."""
    from bench_speed import OTHER_SCRIPTS

    start, end = f"<!-- {name} -->", f"<!-- /{name} -->"
    doc = path.read_text() if path.is_file() else "# Performance\n"
    if OTHER_SCRIPTS not in doc:
        doc = doc.rstrip("\n") + "\n\n" + OTHER_SCRIPTS + "\n"
    block = f"{start}\n{text.rstrip()}\n{end}"
    if start in doc and end in doc:
        doc = doc[: doc.index(start)] + block + doc[doc.index(end) + len(end) :]
    else:
        doc = doc.rstrip("\n") + "\n\n" + block + "\n"
    path.write_text(doc)


if __name__ == "__main__":
    main()
