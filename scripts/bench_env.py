"""Env step cost against the kernel's own loop, per control step, same scene and config.

    .venv/bin/python scripts/bench_env.py                 # N in {10, 1000}, integrator and unicycle
    .venv/bin/python scripts/bench_env.py --robots 10 --dynamics integrator --repeats 5
    .venv/bin/python scripts/bench_env.py --robots 10 --ladder            # CPU time of the step's layers
    .venv/bin/python scripts/bench_env.py --stages                        # where the dict step's time goes

For every (dynamics, N): two episodes of ``mj-saferl run`` give the kernel loop's ``wall_seconds / control_steps``:
the default run (the robot type's default method, critic-sat with the guard) and the paper's critic (method
"critic", no guard), both at the env's speed limits (vmax 1 m/s; unicycle 4 rad/s) and control period = physics
step = 2 ms, ``stop_on_violation = false``; then :func:`mj_saferl.envs.parallel_env` on that scene is stepped with
uniformly random actions, once through PettingZoo's dict API (``env.step({agent: action})``, the actions' dicts
built before the clock starts) and once through the batched array form (``env.step_arrays(u)``, u (N, 2)). Each
is measured ``--repeats`` times alternately and the medians printed; the ratio env / kernel is the figure
(targets: <= 2 at N = 10, <= 1.3 at N = 1000), one table row per kernel loop. Prints a markdown table for
docs/performance.md.
"""

from __future__ import annotations

import argparse
import os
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
# the kernel loops compared: the default run (the robot type's method: critic-sat with the guard) and the paper's
# critic in the compiled kernel (no guard), the rows of the earlier rounds
KERNEL_LOOPS = {"default run (critic-sat + guard)": None, "paper critic": "critic"}


def kernel_step(env, steps: int, method: str | None, cpu: list | None = None) -> float:
    """The kernel loop's wall seconds per control step (summary ``wall_seconds``) of ``mj-saferl run`` on the env's
    scene with ``method`` (None: the default); with ``cpu`` a list, its CPU seconds per control step appended to it
    (time.process_time summed over the loop's kernel.run calls)."""
    import mj_saferl.experiments.episode as episode

    spent = [0.0]
    orig = episode._Run.run

    def timed(self, k_end):
        c = time.process_time()
        try:
            return orig(self, k_end)
        finally:
            spent[0] += time.process_time() - c

    episode._Run.run = timed
    try:
        s = _kernel_summary(env.config, steps, method)
    finally:
        episode._Run.run = orig
    if cpu is not None:
        cpu.append(spent[0] / s["control_steps"])
    return s["wall_seconds"] / s["control_steps"]


def _kernel_summary(env_cfg, steps: int, method: str | None) -> dict:
    cfg = mj_saferl.resolve(
        dynamics=env_cfg.dynamics,
        robots=env_cfg.robots,
        duration=steps * 0.002,
        vmax=env_cfg.vmax,
        stop_on_violation=False,
        **({"turn_rate_max": env_cfg.turn_rate_max} if env_cfg.turn_rate_max is not None else {}),
        **({"method": method} if method is not None else {}),
    )
    return run_episode(cfg, progress=False).summary


def env_step(env, steps: int, batched: bool, seed: int, cpu: list | None = None) -> float:
    """The env's wall seconds per step (random actions); with ``cpu`` a list, its CPU seconds appended."""
    rng = np.random.default_rng(seed)
    lo = env.core.action_low
    U = rng.uniform(lo, -lo, size=(steps, env.core.N, 2)).astype(np.float32)
    env.reset(seed=0)
    if batched:
        c, t = time.process_time(), time.perf_counter()
        for k in range(steps):
            env.step_arrays(U[k])
    else:
        names = env.possible_agents
        acts = [{a: U[k, i] for i, a in enumerate(names)} for k in range(steps)]
        c, t = time.process_time(), time.perf_counter()
        for k in range(steps):
            env.step(acts[k])
    wall = (time.perf_counter() - t) / steps
    if cpu is not None:
        cpu.append((time.process_time() - c) / steps)
    return wall


def env_compiled(env, steps: int, seed: int, cpu: list) -> None:
    """CPU seconds per step of the env's one compiled call alone (``EnvCore._f_step`` on float64 actions, no
    Python around it but the loop), appended to ``cpu``."""
    core = env.core
    lo = core.action_low
    U = np.random.default_rng(seed).uniform(lo, -lo, size=(steps, core.N, 2))
    env.reset(seed=0)
    f, S, g, mode, rep = core._f_step, core._S, core._all, core._critic_mode, core._add_rep
    c = time.process_time()
    for k in range(steps):
        f(S, U[k], g, True, mode, rep)
    cpu.append((time.process_time() - c) / steps)


def ladder(dyn: str, n: int, steps: int, repeats: int) -> None:
    """CPU time per step of the env's layers, each a loop of its own over the same float64 actions, alternated
    ``repeats`` times: the compiled call alone, + the four output copies, EnvCore.advance, EnvCore.step,
    step_arrays (medians and minima)."""
    env = envs.parallel_env(dynamics=dyn, robots=n, duration=steps * 0.002)
    core = env.core
    lo = core.action_low
    U = np.random.default_rng(0).uniform(lo, -lo, size=(steps, n, 2))

    def loop(body):
        env.reset(seed=0)
        c = time.process_time()
        for k in range(steps):
            body(U[k])
        return (time.process_time() - c) / steps

    def compiled(u):
        core._f_step(core._S, u, core._all, True, core._critic_mode, core._add_rep)

    def compiled_copies(u):
        compiled(u)
        return core._obs.copy(), core._reward.copy(), core._cost.copy(), core._newly.copy()

    layers = {
        "compiled call": compiled,
        "+ output copies": compiled_copies,
        "EnvCore.advance": core.advance,
        "EnvCore.step": core.step,
        "step_arrays": env.step_arrays,
    }
    times: dict = {k: [] for k in layers}
    for body in layers.values():
        loop(body)
    for _ in range(repeats):
        for k, body in layers.items():
            times[k].append(loop(body))
    for k, v in times.items():
        print(f"{dyn} N={n} {k}: CPU {statistics.median(v) * 1e6:.2f} us a step (min {min(v) * 1e6:.2f})")
    print(f"load average {os.getloadavg()[0]:.1f}")


def stages(dyn: str, n: int, steps: int, repeats: int) -> list[tuple[str, float]]:
    """Where the dict step's CPU time goes, per step (medians of ``repeats`` alternating loops over the same
    float32 actions' dicts). In the step: the whole ``env.step`` loop, and its three parts called in sequence as
    step does with ``time.process_time_ns`` around each (a clock reading's own cost, measured, taken off each):
    actions dict -> (N, 2) (``_command``), ``EnvCore.advance`` (the compiled step and its Python), the five dicts
    (``_outputs``). Alone (each in a loop of its own on the last step's buffers, warm caches: the per-agent floor
    of CPython and NumPy, not what the step pays after the compiled call has been through the caches): the
    expressions ``_command`` / ``_outputs`` evaluate, one by one."""
    from itertools import repeat

    from mj_saferl.envs.parallel import _INFO0

    env = envs.parallel_env(dynamics=dyn, robots=n, duration=steps * 0.002)
    core = env.core
    lo = core.action_low
    U = np.random.default_rng(0).uniform(lo, -lo, size=(steps, n, 2)).astype(np.float32)
    acts = [{a: U[k, i] for i, a in enumerate(env.possible_agents)} for k in range(steps)]
    agents = list(env.possible_agents)
    pc = time.process_time_ns  # CPU time: wall time counts the other jobs' turns on the cores
    parts = np.zeros(3)

    def in_step(k):
        a = acts[k]
        t0 = pc()
        u = env._command(a)
        t1 = pc()
        core.advance(u)
        t2 = pc()
        env._outputs()
        t3 = pc()
        parts[0] += t1 - t0
        parts[1] += t2 - t1
        parts[2] += t3 - t2

    alone = {
        "actions: list(actions) == agents": lambda k: list(acts[k]) == agents,
        "actions: np.array over the values": lambda k: np.array(list(acts[k].values())),
        "obs dict: fresh array, row views": lambda k: dict(zip(agents, core._obs.copy())),
        "rewards dict": lambda k: dict(zip(agents, core._reward.tolist())),
        "terminations + truncations (kept dicts' copies)": lambda k: (env._false.copy(), env._false.copy()),
        "infos: a template's copies": lambda k: dict(zip(agents, map(dict.copy, repeat(_INFO0, n)))),
        "infos: dict literals (shielded)": lambda k: {
            a: {"cost": c, "shield_change": h}
            for a, c, h in zip(agents, core._cost.tolist(), core.shield_change.tolist())
        },
    }
    times: dict = {"env.step": [], "in the step": [], **{k: [] for k in alone}}
    split: list = []
    for r in range(repeats + 1):  # the first round warms up
        env.reset(seed=0)
        c = time.process_time()
        for k in range(steps):
            env.step(acts[k])
        if r:
            times["env.step"].append((time.process_time() - c) / steps)
        env.reset(seed=0)
        parts[:] = 0.0
        c = time.process_time()
        for k in range(steps):
            in_step(k)
        if r:
            times["in the step"].append((time.process_time() - c) / steps)
            split.append(parts / steps * 1e-9)
        for name, f in alone.items():
            c = time.process_time()
            for k in range(steps):
                f(k)
            if r:
                times[name].append((time.process_time() - c) / steps)
    med = {k: statistics.median(v) for k, v in times.items()}
    # what one reading of the clock adds to an interval between two (a system call here): taken off every part
    c0 = pc()
    for _ in range(steps):
        pc()
    tick = (pc() - c0) / (steps + 1) * 1e-9
    sp = np.median(np.array(split), axis=0) - tick
    rows = [("env.step", med["env.step"]), ("in the step: actions dict -> (N, 2) (_command)", sp[0])]
    rows += [("in the step: EnvCore.advance", sp[1]), ("in the step: the five dicts (_outputs)", sp[2])]
    rows += [(f"alone: {k}", med[k]) for k in alone]
    for name, v in rows:
        print(f"{dyn} N={n} {name}: {v * 1e6:.2f} us ({v / n * 1e9:.0f} ns an agent)")
    print(f"(a clock reading: {tick * 1e6:.2f} us, taken off each part in the step)")
    print(f"load average {os.getloadavg()[0]:.1f}", flush=True)
    return rows


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--robots", type=int, nargs="+", default=[10, 1000])
    ap.add_argument("--dynamics", nargs="+", default=["integrator", "unicycle"])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--doc", action="store_true", help="write the table into docs/performance.md")
    ap.add_argument("--ladder", action="store_true", help="only: CPU time of the env step's layers (Python's share)")
    ap.add_argument("--stages", action="store_true", help="only: CPU time of the dict step's parts, in and outside it")
    args = ap.parse_args(argv)
    if args.ladder:
        for dyn in args.dynamics:
            for n in args.robots:
                ladder(dyn, n, STEPS.get(n, 200), max(args.repeats, 9))
        return
    if args.stages:
        for dyn in args.dynamics:
            for n in args.robots:
                stages(dyn, n, STEPS.get(n, 200), max(args.repeats, 5))
        return
    start, load0 = time.strftime("%Y-%m-%d %H:%M", time.gmtime()), os.getloadavg()[0]
    rows = []
    for dyn in args.dynamics:
        for n in args.robots:
            steps = STEPS.get(n, 200)
            env = envs.parallel_env(dynamics=dyn, robots=n, duration=steps * 0.002)
            env_v = envs.parallel_env(dynamics=dyn, robots=n, duration=steps * 0.002, copy=False)
            for method in KERNEL_LOOPS.values():  # compile / warm up
                kernel_step(env, 10, method)
            env_step(env, 10, True, 0)
            env_step(env, 10, False, 0)
            env_step(env_v, 10, False, 0)
            k: dict = {name: [] for name in KERNEL_LOOPS}
            kc: dict = {name: [] for name in KERNEL_LOOPS}
            d, v, b = [], [], []
            dc: list = []
            vc: list = []
            bc: list = []
            rc: list = []
            for r in range(args.repeats):
                for name, method in KERNEL_LOOPS.items():
                    k[name].append(kernel_step(env, steps, method, kc[name]))
                d.append(env_step(env, steps, False, r, dc))
                v.append(env_step(env_v, steps, False, r, vc))
                b.append(env_step(env, steps, True, r, bc))
                env_compiled(env, steps, r, rc)
            dm, vm, bm = statistics.median(d), statistics.median(v), statistics.median(b)
            dcm, vcm, bcm, rcm = (statistics.median(x) for x in (dc, vc, bc, rc))
            for name in KERNEL_LOOPS:
                km, kcm = statistics.median(k[name]), statistics.median(kc[name])
                cpu = (dcm / kcm, vcm / kcm, bcm / kcm, rcm / kcm)
                rows.append((dyn, n, name, km, dm, vm, bm, TARGETS.get(n), cpu))
                print(
                    f"{dyn} N={n} against the {name}: kernel {km * 1e6:.1f} us/step, env dict {dm * 1e6:.1f} us "
                    f"({1 / dm:.0f} steps/s, {dm / km:.2f}x), copy=False {vm * 1e6:.1f} us ({vm / km:.2f}x), env "
                    f"arrays {bm * 1e6:.1f} us ({1 / bm:.0f} steps/s, {bm / km:.2f}x); CPU time: kernel "
                    f"{kcm * 1e6:.1f} us, ratios dicts {cpu[0]:.2f} / copy=False {cpu[1]:.2f} / arrays {cpu[2]:.2f} "
                    f"/ the compiled call alone {cpu[3]:.2f}",
                    flush=True,
                )
    lines = [
        "| dynamics | N | kernel loop | kernel loop / control step | env.step (dicts) | steps/s | ratio "
        "| dicts, copy=False | ratio | env.step_arrays | steps/s | ratio | target (the default dicts; arrays) "
        "| CPU-time ratios: dicts / copy=False / arrays / compiled call alone |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for dyn, n, name, k, d, v, b, tgt, cpu in rows:
        t = (
            ""
            if tgt is None
            else f"≤ {tgt:g}: dicts {'met' if d / k <= tgt else 'not met'}, arrays "
            f"{'met' if b / k <= tgt else 'not met'}"
        )
        lines.append(
            f"| {dyn} | {n} | {name} | {k * 1e6:.1f} µs | {d * 1e6:.1f} µs | {1 / d:.0f} | {d / k:.2f} "
            f"| {v * 1e6:.1f} µs | {v / k:.2f} | {b * 1e6:.1f} µs | {1 / b:.0f} | {b / k:.2f} | {t} "
            f"| {cpu[0]:.2f} / {cpu[1]:.2f} / {cpu[2]:.2f} / {cpu[3]:.2f} |"
        )
    table = "\n".join(lines)
    print("\n" + table)
    if args.doc:
        when = f"{start} - {time.strftime('%H:%M', time.gmtime())} UTC, load average {load0:.1f} - {os.getloadavg()[0]:.1f}"
        write_block(DOC, "bench_env", ENV_SECTION.format(table=table, repeats=args.repeats, when=when))
        print(f"wrote {DOC}")


DOC = Path(__file__).resolve().parent.parent / "docs" / "performance.md"
ENV_SECTION = """## Environment step (mj_saferl.envs)

Command: `python scripts/bench_env.py --repeats {repeats} --doc`. Per control period (2 ms, one physics step): two
kernel loops of `mj-saferl run` on the env's scene (`wall_seconds / control_steps`, vmax = 1 m/s, unicycle 4 rad/s,
`stop_on_violation = false`): the **default run** (the robot type's default method, critic-sat with the guard in
the compiled kernel: what `mj-saferl run` does since round 5) and the **paper critic** (method "critic", no guard:
the kernel loop of the earlier rounds' tables, kept for continuity), against `parallel_env(...)` on the same Config
stepped with uniformly random actions through PettingZoo's dict API (`env.step`, the default `copy=True`; the bar is
measured on it), the same with the opt-in `copy=False`, and `env.step_arrays(u)` (u (N, 2) in, arrays out); medians
of {repeats} alternating repeats, one row per kernel loop (the env's columns are the same in both rows). The last
column is the same comparison in CPU time (`time.process_time` around the env's step loop and summed over the kernel
loop's `kernel.run` calls): less moved by the other jobs' scheduling than wall time, though not free of them (the two
cores' caches and hyperthreads are shared); "compiled call alone" is the env's one compiled step (`EnvCore._f_step`)
called in a bare loop, i.e. the env step without any of its Python.

{table}

This table: {when}.

**Against the bar** (round 6's run of this command, 2026-12-21 22:14-22:15 UTC, load 5.4-6.0, the table as this round
wrote it; ratios integrator N = 10 / N = 1000, unicycle N = 10 / N = 1000, wall, CPU in brackets): the dict form
against the default run's loop 2.32 / 2.25, 2.54 / 1.78 (CPU 2.37 / 2.34, 2.51 / 1.79), against the paper critic's
3.19 / 3.26, 3.04 / 2.51: **not met** (bars 2 and 1.3); `copy=False` 2.13 / 2.05, 2.33 / 1.34 against the default
run (CPU 2.12 / 2.06, 2.26 / 1.49); `step_arrays` 1.37 / 0.83, 1.56 / 0.71 against the default run and 1.89 / 1.21,
1.87 / 1.00 against the paper critic: **met** in all eight rows. A second run of the same command on the final tree
of this round (a93d9ea, 22:44 UTC, load 3.3-4.0, not written here): dicts against the default run 2.50 / 2.63, **1.71**
/ 1.80 (CPU 2.38 / 2.29, 1.67 / 1.80), i.e. the unicycle's N = 10 bar met in that run and not in the table's; against
the paper critic 3.43 / 3.05, 2.37 / 2.62; `copy=False` 2.13 / 1.91, 1.48 / 1.42 (default run); `step_arrays` 1.32 /
0.96, 0.98 / 0.76 (default run), 1.81 / 1.11, 1.36 / 1.10 (paper critic): met in all eight rows again. Why the dict
form stays above the bar (but for that one run): the floor, below.

**Round 6 (this round): the dict step.** What changed (`mj_saferl/envs/parallel.py`):

- Terminations and truncations are copies of dicts kept per set of live agents (`dict.copy` clones the hash table:
  0.16 µs for both at N = 10, 0.2 µs at N = 1000, against ~1.1 µs / ~70 µs for two `dict.fromkeys`); where agents
  finished in the period, only theirs are set (`np.flatnonzero` of the newly finished rows).
- Infos: one fresh `{{"cost", "shield_change"}}` dict per agent and step, still (SB3's and SuperSuit's wrappers write
  into info dicts, and a user who keeps them must not see the next step's), but made as copies of one template
  (`map(dict.copy, repeat(...))`) with the costs set where they are 1, unless a shield or the Config's guard can
  change the commands (then dict literals with both values).
- Actions: the usual dict (every live agent, in order) through one `np.array` over its values, whose shape (n, 2)
  checks every action at once, and that array goes to the core as it is (float32 or float64: no copy into the
  float64 buffer). The round-5 path (`np.concatenate` and a reshape) took a (3,) and a (1,) action as two rows of
  (2,); now that is a one-line error, as is an action for a name that is no agent (a KeyError before).
  `np.array` against `np.concatenate` plus a length check inside the step (throwaway A/B, the two `_command`s
  alternately in one process, 9 repeats, CPU medians, integrator, 2026-12-21 21:59 UTC, load 6.0): 0.935x the
  step's time at N = 10, 1.008x at N = 1000.
- `parallel_env(copy=False)`, opt-in (as Gymnasium's vector envs' `copy=False`): one observations dict kept by the
  env (a new one when agents finish) whose values are views of the core's buffer, overwritten by the next step.
  Throwaway A/B (a copy=True and a copy=False env alternately in one process, 9 repeats, CPU medians, integrator,
  22:04 UTC, load 5.5-6.0): 24.7 against 26.9 µs a step at N = 10 (0.92x), 1134 against 1402 µs at N = 1000 (0.81x).
  Tested: the same values as the default step by step, and PettingZoo's parallel_api_test passes on it.
- A bug found on the way: a unicycle that starts inside its goal region leaves the scene at reset, but stayed an
  agent that could never finish; once the others had left, the kernel stepped nothing (its FINISHED), the env never
  reached its truncation and every call wrote a log row past the buffer's end (a segfault, or "double free or
  corruption", seen with `robots=8, start_box=0.6, goal_circle_radius=1.5, seed=4`). Such robots are finished from
  the start now (not among `agents` after reset), and the kernel's FINISHED ends the env's episode
  (`summary()["env_ended"]`: "all_left"; "all_reached" when it is Config end_when_reached with every robot at its
  goal); `tests/test_envs.py`.

Same episodes: 21 episodes of the dict API (integrator and unicycle; shield None, "critic", "guard"; actions in
order, in reversed order every 5th step, one agent missing every 7th, float64 every other step; 8 robots, 10 ms
periods, a mix of random and goal-seeking actions, so agents finish at different steps) recorded on main (6a5ad87)
and on this tree: every observation, reward, termination, truncation and info (values, types, key order) and the
summary (without its seconds) identical (a throwaway script, 2026-12-21 21:45-21:59 UTC; again on the final tree,
22:44 UTC). Three more (seed 4, a
unicycle starting in its goal region) ran into the bug above on main.

Main before this round's changes (6a5ad87, round 5's bench, its kernel loop the paper critic; 2026-12-21 21:33-21:38
UTC, load average 0.1 at the start, 3.7 at the end): dicts integrator 3.85 (N = 10) / 3.12 (N = 1000), unicycle 3.87
/ 2.56; step_arrays 1.78 / 1.07, 1.78 / 1.06 (CPU: dicts 4.00 / 3.15, 3.65 / 2.56). Main's dict step against this
tree's (a throwaway A/B: main's `MultiRobotParallelEnv.step` source executed on the same
env as this tree's step, alternately, 9 repeats of 2000 / 100 steps, CPU medians; 2026-12-21 22:13 UTC, load 5.9):
integrator N = 10 30.5 -> 25.8 µs (0.84x), N = 1000 1190 -> 1119 µs (0.94x); unicycle 35.2 -> 30.6 µs (0.87x),
1571 -> 1550 µs (0.99x).

Where the dict step's time goes, and the floor (`python scripts/bench_env.py --stages`: CPU time per step, medians
of 5 alternating repeats; in the step: `_command`, `EnvCore.advance` and `_outputs` called in sequence with a CPU
clock reading around each (~1.2 µs a reading here, a system call; taken off each part, but the readings still
disturb the caches at N = 10); alone: each expression of `_command` / `_outputs` in a loop of its own on the last
step's buffers, warm caches. 2026-12-21 22:11-22:12 UTC, load 6.0-6.1; integrator, unicycle in brackets):

| N = 10 | µs a step | N = 1000 | µs a step |
|---|---|---|---|
| env.step | 26.5 (32.3) | env.step | 1334 (1450) |
| in the step: actions -> (N, 2) | 5.3 (5.5) | in the step: actions -> (N, 2) | 248 (225) |
| in the step: EnvCore.advance | 16.8 (19.8) | in the step: EnvCore.advance | 497 (674) |
| in the step: the five dicts | 9.6 (9.6) | in the step: the five dicts | 625 (549) |
| alone: list(actions) == agents | 0.26 (0.34) | alone: list(actions) == agents | 11 (9) |
| alone: np.array over the actions | 2.70 (2.95) | alone: np.array over the actions | 213 (193) |
| alone: obs dict (fresh array, row views) | 2.05 (2.11) | alone: obs dict | 189 (163) |
| alone: rewards dict | 1.10 (1.07) | alone: rewards dict | 77 (69) |
| alone: terminations + truncations | 0.16 (0.14) | alone: terminations + truncations | 0.2 (0.2) |
| alone: infos, template copies | 1.84 (1.66) | alone: infos, template copies | 154 (137) |
| alone: infos, dict literals (shielded) | 2.40 (2.39) | alone: infos, dict literals | 246 (225) |

The floor at N = 1000: the dicts' Python alone, warm, is ~0.64 µs an agent (actions 0.22, the row view 0.19, the
reward 0.08, the info dict 0.15: one NumPy array object and two dicts' worth of entries per agent), 644 µs a step
for the integrator. The bar of 1.3x the default run's loop (in the bench run just before these, `--repeats 5`,
finished 22:11 UTC: 514 µs CPU a control step at N = 1000, load 6) leaves 668 µs for the whole step, of which the compiled step alone takes
0.76x the loop's (~390 µs): ~0.28 µs an agent for the dicts, under half of what CPython and NumPy take to make them
even with warm caches; (compiled + warm Python) / loop is ~2.0, and the step measures 2.4. Against the paper critic's
loop (369 µs CPU in that run; no guard) the same floor is ~2.8 (the step: 3.40). At N = 10 the warm Python is ~8.1 µs (actions 3.0,
obs 2.1, rewards 1.1, ends 0.2, infos 1.8) plus ~1.3 µs of `EnvCore.advance`'s own Python (advance against its
compiled call, each in a loop of its own: 12.35 against 11.05 µs, throwaway, 21:50 UTC, load 5.5): with the compiled call alone
(1.01x the default run's loop of 10.5 µs CPU) that is ~1.9x, at the bar; the step measures ~2.5x, because in
sequence the parts run with the caches the compiled step left (in the step 5.3 µs of actions and 9.6 µs of dicts
against 3.0 and 5.2 µs alone). Against the paper critic's loop (7.9 µs CPU at N = 10) the compiled call alone is
1.35x, leaving 5 µs for ≥ 8 µs of Python. What goes below this floor is not PettingZoo's per-agent dicts: `step_arrays` (met at both sizes
against both loops in this round's two full runs, 22:05-22:11 and the table's) or, part of the way, `copy=False`
(its saving is the obs dict's row views).

### Earlier rounds

(Written in their rounds: "this tree" / "this round" is the round's own.)

**The merged tree of round 5** (lead, `python scripts/bench_env.py --repeats 5`, 2026-12-21 20:44–20:46 UTC, load
average 1.1–2.2, i.e. one niced comparison beside it at most; the kernel's loop is the paper's critic, as above):
step_arrays integrator **1.79** (N = 10) / **1.06** (N = 1000), unicycle **1.88** / **1.10** (CPU 1.81 / 1.07,
1.89 / 1.10): **both bars met for the array form**; the dict form 5.18 / 3.26 and 3.52 / 2.56 (CPU 5.23 / 3.27,
3.54 / 2.57): **not met**. The kernel's loop at this load: 8.7 / 372.7 µs (integrator), 9.5 / 533.2 µs (unicycle)
per control step.

Round 5's table (2026-12-21 20:00 - 20:01 UTC, load average 5.4 - 5.9; its integrator rows: dicts 5.12 / 3.45, arrays 2.33 / 0.90; unicycle 3.15 / 3.13, 1.52 / 1.00, against the paper critic) and its other runs (2026-12-21, no idle minute to be had; step_arrays ratio, wall / CPU
time): the round-4 tree (main 3344877) and this one alternately in separate processes, `--robots 10 --repeats 5`,
19:53-19:58 UTC, load 6.0-6.3, integrator; unicycle: old 2.72 / 2.66, 2.74 / 2.94; 2.49 / 2.48, 2.06 / 2.11, new
3.12 / 2.17, 1.91 / 1.83; 1.83 / 1.79, 1.97 / 2.01. The first full run of this tree (19:47-19:49, load 6.4-6.2):
integrator 1.50 (N = 10) / 0.93 (N = 1000), unicycle 1.40 / 1.50 (CPU 1.42 / 0.92, 1.45 / 1.49). Unicycle N = 1000
alternately (`--robots 1000 --dynamics unicycle`, 19:50-19:53, load ~6.3): old 1.38, 1.79, new 1.28, 0.86: at this
load the N = 1000 figure moves by ±40 % between runs of the same tree. Summed up, N = 10, this tree's four runs (the table's
included): integrator 1.50, 3.12, 1.91, 2.33 (CPU 1.42, 2.17, 1.83, 2.42), unicycle 1.40, 1.83, 1.97, 1.52 (CPU 1.45,
1.79, 2.01, 1.49); the old tree's two paired runs: integrator 2.72, 2.74 (CPU 2.66, 2.94), unicycle 2.49, 2.06 (CPU
2.48, 2.11). The array form is about a quarter below the old tree at N = 10 and at or under the bar in 6 of 8 runs
(CPU: 6 of 8), but not with a margin that survives this load for the integrator; an idle run is still owed.

Before this round (round 4, same command): idle figures of its final tree (lead, 2026-12-21 17:58 UTC, nothing
else running): step_arrays integrator 2.50 (N = 10) / 1.28 (N = 1000), unicycle 2.26 / 0.90; dicts 4.64 / 3.38 and
3.89 / 3.21; the compiled call alone 1.79 / 1.22 and 1.64 / 1.32. Under load its runs of 2026-12-21 read (step_arrays
ratio, integrator N = 10 / 1000, unicycle N = 10 / 1000): 16:43 2.31 / 1.40 / 2.30 / 1.23, 16:50 2.77 / 1.36 / 2.15
/ 1.43, 16:56 2.21 / 2.30 / 3.92 / 1.12 (load 5.4-6.1): one run's figure moves by tens of percent at such a load.

What is compared: both sides step the same scene once per control period with the same physics, audit of every
pair (centre and swept distance), contact sensor and log rows; the kernel's loop also runs Algorithm 1 for every
robot (the env's random actions do not: that is the user's policy), the env also builds the observation (K
nearest neighbours), the reward, the cost and the API's return values. Random actions also make contacts the
critic avoids, which makes mj_step dearer on the env's side. (Not at this benchmark's N = 10 scene: MuJoCo's ncon
averaged 0 over 2000 random-action steps of it, 2026-12-21 18:31 UTC.) Only ratios are comparable, and only roughly: the
2 cores are shared with other jobs, and the kernel's own figure moves with the load as much as the env's. Runs
of 2026-12-21 (load average 4.5-7), ratios dicts / arrays: 13:52 integrator N = 10 4.16 / 2.32, N = 1000
4.01 / 1.16, unicycle N = 10 3.97 / 2.16, N = 1000 2.49 / 1.05 (kernel at N = 1000: 1258 µs per control step);
14:07 4.27 / 2.07, 3.79 / 1.42, 3.53 / 2.05, 3.12 / 1.23 (kernel at N = 1000: 1551 µs; the table of round 3). The round-2 table (2026-12-16, load ~8) read 4.62 / 2.58,
1.85 / 0.73, 2.99 / 1.74, 1.81 / 0.85 with the kernel at N = 1000 at 6180 µs, i.e. its dict rows looked closer to
the bar because the kernel's side was slowed by the load more than the env's Python.

How an env step runs: one compiled call (`envs.core._env_step`: the commands, `kernel.run_kept` for one control step
in its external mode, the arrivals, observation, reward, cost, ends) on a numba StructRef that holds every array and
group the step touches, so a call unboxes one pointer instead of ~50 arrays; the guard and Python methods take the
same pieces with Python between them (a test checks both paths give identical results). `step_arrays` adds the
argument checks and four fresh output arrays. The dict form (`env.step`) builds PettingZoo's five dicts from the
core's buffers (`EnvCore.advance`, no intermediate copies): one fresh obs array whose rows are the agents'
observations (never a view of a buffer the next step overwrites: PettingZoo's API does not promise that
observations stay valid, but replay buffers keep them), rewards and costs as Python floats from one `.tolist()`
each, `dict.fromkeys` for the terminations of a period in which nobody finished and for the truncations, and
one `{{"cost", "shield_change"}}` dict per agent (fresh each step: wrappers such as SB3's monitors write into
info dicts).

What changed in the step in round 5:

- `kernel.run`'s set-up is kept across an episode's calls: `kernel.run_kept(k_end, mj_step, P, M, st, C, L, X)` is
  the loop with its scratch X from the caller (`kernel.loop_scratch(st)`, a `LoopScratch`: cos/sin of the headings,
  the critic's and the guard's scratch, the candidate pairs and their count, the audit's Verlet list), and
  `kernel.run` is `run_kept` with a fresh one (the kernel's own loop: its logs bit-identical, below). The env keeps
  one X per episode: per call no 14 fresh arrays, no scan of the candidate pairs (the last call's audit's pairs are
  at the current positions) and no rebuild of the Verlet list.
- The observation takes the audit's candidate pairs (all pairs up to 64 robots; on the grid those within
  max(r, R) + reach, used when they cover the observation's radius max(R, r + cost_margin)) instead of a scan of its
  own; `_neighbours` keeps those within the radius by `pairs_within`'s own test, and orders equal distances by
  the neighbour's index (what the dense scan's order gave), so the observation is the same
  (`tests/test_env_step.py`).
- After the run, `read_and_arrive` only where robots leave the scene (unicycles), on the kept cos/sin buffer; an
  integrator's positions are those the run's last physics step read and checked.
- The env's compiled helpers are `inline="always"`: a call of a compiled function that takes the kernel's groups
  costs ~0.5 µs at N = 10 however little it does (`kernel._read_and_arrive(P, M, st, C, cs)` called in a compiled
  loop: 633 ns a call, against 108 ns for the `_read` it does on the same arrays; 2026-12-21 19:15 UTC, load ~7).
- float32 actions (the action Box's dtype: a policy's or a space sample's) go to a float32 specialisation of the
  compiled step instead of being copied into the float64 buffer.
- Start-up: the StructRef is built by a cached compiled constructor (`envs.core._new_state`). The proxy class's
  own constructor is compiled at its first use in every process and never cached: the first `reset()` of every
  process took 60-100 s at this round's load (cProfile of one: 93.9 s of 101.7 s in `StructRefProxy.__new__`'s
  compile; 2026-12-21 18:55 UTC, load ~7). Now: import + `parallel_env(...)` 2.3-2.8 s, first `reset()` 3.4-3.8 s
(19:59 UTC, load ~5.6, two fresh processes, numba's cache warm).

Where the N = 10 step goes (`python scripts/bench_env.py --robots 10 --ladder`: each layer of the step in a loop of
its own, 9 alternating repeats, CPU time, minima; 2026-12-21 19:58 UTC, load 6.0; round 4's at 16:54, load 6.0-6.1,
in brackets): the compiled call alone 12.8 µs (15.2) integrator / 15.9 µs (17.8) unicycle, with the four output
copies 14.9 (17.3) / 17.9 (20.0), `EnvCore.step` 16.4 (19.5) / 19.5 (22.8), `step_arrays` 16.8 (20.2) / 20.4
(22.6). Through numba entry points (a throwaway script, medians of 5 alternating repeats, integrator N = 10, 19:22
UTC, load ~7, this tree before the helpers were inlined): the kernel loop's step 9.2 µs, of it mj_step 5.6 µs
(called in a compiled loop); one external `kernel.run_kept` step with the kept scratch 11.4 µs, the entry point's
unboxing (a StructRef, an array, four scalars: 0.8 µs) included. What the env step still pays beyond the loop's
step is mostly calls that take the kernel's groups (above: `run_kept` itself, and inside it `_read_and_arrive`,
`limit`, the log) and the observation; the compiled call alone is 1.2-1.6x the loop's step in this round's CPU
columns, the Python around it (checks, four copies, bookkeeping) ~4 µs.

Round 5's account of the dict rows (the dict building it describes is what round 6 changed, above): that Python work is per agent, and it alone exceeds the bar. Staged
timings inside the step loop (round 4: `time.perf_counter` between the stages, 100 steps at N = 1000 integrators,
load ~4.5): actions dict -> (N, 2) 0.64 ms, the compiled step 1.97 ms, obs dict 1.21 ms, rewards 0.40 ms,
terminations + truncations 0.42 ms, infos 1.2-3.8 ms, i.e. 3-4 µs per agent against a kernel loop of
~1.3 µs per robot and control step; at N = 10 the same stages took ~45 µs against a kernel step of 16-36 µs.
A bar of 1.3x at N = 1000 leaves ~0.2 µs per agent for five dict entries, a row view and an info dict, which
CPython does not reach on this machine; at N = 10 the dict form's ~20-25 µs of Python over `EnvCore.advance`
(this round's CPU columns: dicts - arrays ~2x the loop's step) is twice the whole bar's room. Not changed this round:
the dict building is what round 4 left. The batched form (`step_arrays`) is the fast path.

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
