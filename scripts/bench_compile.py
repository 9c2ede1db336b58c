"""First-run compile cost of the kernel: what one default episode compiles, per numba:compile event.

    NUMBA_CACHE_DIR=$(mktemp -d) .venv/bin/python scripts/bench_compile.py     # cold: an empty cache
    NUMBA_CACHE_DIR=<the same dir> .venv/bin/python scripts/bench_compile.py   # warm: loads numba's cache

Runs ``mj_saferl.run_episode`` of 10 single integrators for 1 s and prints the process's wall and CPU time, the
outermost compiles (a function compiled inside another's compile counts in the outer one) with their wall and CPU
time, the number of specialisations per function, and numba's own timers of ``kernel.run`` (``llvm_lock``: the
LLVM part). Numbers in docs/performance.md ("Kernel compile time").
"""

from __future__ import annotations

import time
from collections import Counter

T_START, C_START = time.perf_counter(), time.process_time()

from numba.core import event  # noqa: E402  (after the clock starts: its import is part of the cost)

RECORDS: list = []  # (qualname, module, wall s, cpu s, compiles still open when it ended)


class _Listener(event.Listener):
    def __init__(self):
        self.open: dict = {}

    def on_start(self, ev):
        self.open[id(ev.data["dispatcher"]), str(ev.data["args"])] = (time.perf_counter(), time.process_time())

    def on_end(self, ev):
        t0, c0 = self.open.pop((id(ev.data["dispatcher"]), str(ev.data["args"])), (None, None))
        if t0 is not None:
            f = ev.data["dispatcher"].py_func
            RECORDS.append(
                (f.__qualname__, f.__module__, time.perf_counter() - t0, time.process_time() - c0, len(self.open))
            )


def main() -> None:
    event.register("numba:compile", _Listener())
    import mj_saferl
    from mj_saferl.core import kernel

    mj_saferl.run_episode(mj_saferl.resolve(robots=10, duration=1.0))
    wall, cpu = time.perf_counter() - T_START, time.process_time() - C_START
    top = [r for r in RECORDS if r[4] == 0]
    print(f"total wall {wall:.1f} s cpu {cpu:.1f} s; compile events {len(RECORDS)}, outermost {len(top)}")
    for name, mod, w, c, _ in sorted(top, key=lambda r: -r[3])[:15]:
        print(f"  {mod}.{name}: wall {w:.1f} s cpu {c:.1f} s")
    print("specialisations per function:", Counter(f"{m}.{n}" for n, m, *_ in RECORDS).most_common(8))
    for sig in kernel.run.signatures:
        timers = (kernel.run.get_metadata(sig) or {}).get("timers", {})  # None when loaded from the cache
        print("kernel.run timers (s):", {k: round(v, 1) for k, v in timers.items()})


if __name__ == "__main__":
    main()
