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
critic avoids, which makes mj_step dearer on the env's side. Only ratios are comparable, and only roughly: the
2 cores are shared with other jobs, and the kernel's own figure moves with the load as much as the env's. Runs
of 2026-12-21 (load average 4.5-7), ratios dicts / arrays: 13:52 integrator N = 10 4.16 / 2.32, N = 1000
4.01 / 1.16, unicycle N = 10 3.97 / 2.16, N = 1000 2.49 / 1.05 (kernel at N = 1000: 1258 µs per control step);
14:07 the table above (kernel at N = 1000: 1551 µs). The round-2 table (2026-12-16, load ~8) read 4.62 / 2.58,
1.85 / 0.73, 2.99 / 1.74, 1.81 / 0.85 with the kernel at N = 1000 at 6180 µs, i.e. its dict rows looked closer to
the bar because the kernel's side was slowed by the load more than the env's Python.

How an env step runs: one compiled call (`envs.core._env_step`: the commands, `kernel.run` for one control step in
its external mode, arrivals, observation, reward, cost, ends) on a numba StructRef that holds every array and group
the step touches, so a call unboxes one pointer instead of ~50 arrays; the guard and Python methods take the same
pieces with Python between them (a test checks both paths give identical results). `step_arrays` adds the
argument checks and four fresh output arrays. The dict form (`env.step`) builds PettingZoo's five dicts from the
core's buffers (`EnvCore.advance`, no intermediate copies): one fresh obs array whose rows are the agents'
observations (never a view of a buffer the next step overwrites: PettingZoo's API does not promise that
observations stay valid, but replay buffers keep them), rewards and costs as Python floats from one `.tolist()`
each, `dict.fromkeys` for the terminations of a period in which nobody finished and for the truncations, and
one `{{"cost", "shield_change"}}` dict per agent (fresh each step: wrappers such as SB3's monitors write into
info dicts).

Why the dict rows stay above the targets: that Python work is per agent, and it alone exceeds the bar. Staged
timings inside the step loop (`time.perf_counter` between the stages, 100 steps at N = 1000 integrators, load
~4.5): actions dict -> (N, 2) 0.64 ms, the compiled step 1.97 ms, obs dict 1.21 ms, rewards 0.40 ms,
terminations + truncations 0.42 ms, infos 1.2-3.8 ms, i.e. 3-4 µs per agent against a kernel loop of
~1.3 µs per robot and control step; at N = 10 the same stages take ~45 µs against a kernel step of 16-36 µs.
A bar of 1.3x at N = 1000 leaves ~0.2 µs per agent for five dict entries, a row view and an info dict, which
CPython does not reach on this machine. The batched form is the fast path (`step_arrays`: 1.05-1.42 at
N = 1000, around the bar; 2.05-2.32 at N = 10, most of it the Python around one compiled call: in one run (min
of 5 alternating repeats) the compiled call alone took 31 µs, `EnvCore.advance` 56 µs, `step_arrays` 72 µs,
against 26 µs per control step for the kernel's loop).

Left for the kernel (kernel.py, not changed here): in its external mode `kernel.run` allocates a fresh
`workspace(N)` and rescans the candidate pairs (`pairs_within`) on every call, and the env's observation scans
them again. Measured through numba entry points: `pairs_within` at N = 1000 ~111 µs (min of 5), ~8 % of the env's
compiled step; workspace(N) a few µs. Keeping the workspace and the last audit's candidate pairs in a group the
caller passes in (e.g. a field of `Counters` or a `Workspace` argument) would save one or two of those scans per
env step.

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
