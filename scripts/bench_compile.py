"""First-run compile cost of the kernel: what one default episode compiles, per numba:compile event.

    NUMBA_CACHE_DIR=$(mktemp -d) .venv/bin/python scripts/bench_compile.py     # cold: an empty cache
    NUMBA_CACHE_DIR=<the same dir> .venv/bin/python scripts/bench_compile.py   # warm: loads numba's cache
    ... scripts/bench_compile.py --dynamics unicycle --method critic-sat       # another kernel specialisation

Runs ``mj_saferl.run_episode`` of 10 robots for 1 s and prints the process's wall and CPU time, the outermost
compiles (a function compiled inside another's compile counts in the outer one) with their wall and CPU time,
the functions with the most CPU of their own (a compile minus the compiles it triggered; ``inline="always"``
helpers count in their caller), the number of specialisations per function, and numba's own timers of
``kernel.run`` (``llvm_lock``: the LLVM part). Numbers in docs/performance.md ("Kernel compile time").
"""

from __future__ import annotations

import argparse
import time
from collections import Counter, defaultdict

T_START, C_START = time.perf_counter(), time.process_time()

from numba.core import event  # noqa: E402  (after the clock starts: its import is part of the cost)

RECORDS: list = []  # (qualname, module, wall s, cpu s, compiles still open when it ended, own cpu s)


class _Listener(event.Listener):
    def __init__(self):
        self.open: dict = {}
        self.stack: list = []  # the open compiles' keys, innermost last, with the CPU their children took

    def on_start(self, ev):
        key = id(ev.data["dispatcher"]), str(ev.data["args"])
        self.open[key] = (time.perf_counter(), time.process_time())
        self.stack.append([key, 0.0])

    def on_end(self, ev):
        key = id(ev.data["dispatcher"]), str(ev.data["args"])
        t0, c0 = self.open.pop(key, (None, None))
        children = 0.0
        if self.stack and self.stack[-1][0] == key:
            children = self.stack.pop()[1]
        if t0 is not None:
            cpu = time.process_time() - c0
            if self.stack:
                self.stack[-1][1] += cpu
            f = ev.data["dispatcher"].py_func
            RECORDS.append(
                (f.__qualname__, f.__module__, time.perf_counter() - t0, cpu, len(self.open), cpu - children)
            )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dynamics", default="integrator")
    ap.add_argument("--method", default="critic")
    a = ap.parse_args()
    event.register("numba:compile", _Listener())
    import mj_saferl
    from mj_saferl.core import kernel

    mj_saferl.run_episode(mj_saferl.resolve(robots=10, duration=1.0, dynamics=a.dynamics, method=a.method))
    wall, cpu = time.perf_counter() - T_START, time.process_time() - C_START
    top = [r for r in RECORDS if r[4] == 0]
    print(
        f"{a.dynamics} {a.method}: total wall {wall:.1f} s cpu {cpu:.1f} s; compile events {len(RECORDS)}, "
        f"outermost {len(top)}"
    )
    for name, mod, w, c, *_ in sorted(top, key=lambda r: -r[3])[:15]:
        print(f"  {mod}.{name}: wall {w:.1f} s cpu {c:.1f} s")
    own: dict = defaultdict(float)
    for name, mod, *_, c_own in RECORDS:
        own[f"{mod}.{name}"] += c_own
    print(
        "own cpu s:",
        ", ".join(f"{k.rsplit('.', 1)[-1]} {v:.1f}" for k, v in sorted(own.items(), key=lambda kv: -kv[1])[:14]),
    )
    print("specialisations per function:", Counter(f"{m}.{n}" for n, m, *_ in RECORDS).most_common(8))
    for sig in kernel.run.signatures:
        timers = (kernel.run.get_metadata(sig) or {}).get("timers", {})  # None when loaded from the cache
        print("kernel.run timers (s):", {k: round(v, 1) for k, v in timers.items()})


if __name__ == "__main__":
    main()
