"""First-run compile cost of the kernel: what one default episode compiles, per numba:compile event.

    NUMBA_CACHE_DIR=$(mktemp -d) .venv/bin/python scripts/bench_compile.py     # cold: an empty cache
    NUMBA_CACHE_DIR=<the same dir> .venv/bin/python scripts/bench_compile.py   # warm: loads numba's cache
    ... scripts/bench_compile.py --dynamics unicycle --method critic-sat       # another kernel specialisation
    ... scripts/bench_compile.py --stages                                      # + CPU per numba stage and library

Runs ``mj_saferl.run_episode`` of 10 robots for 1 s and prints the process's wall and CPU time, the outermost
compiles (a function compiled inside another's compile counts in the outer one) with their wall and CPU time,
the functions with the most CPU of their own (a compile minus the compiles it triggered; ``inline="always"``
helpers count in their caller), the number of specialisations per function, and numba's own timers of
``kernel.run_kept`` (``llvm_lock``: the LLVM part). ``--stages`` also times numba's stages (its typing, lowering, LLVM
function and module passes, machine code emission, ...: the CPU each took minus the stages nested in it) and the LLVM
work per compiled library (a library holds a function and a copy of everything it calls that is not inlined at the
IR level, so a callee's code is optimised and emitted again in every caller). Numbers in docs/performance.md
("Kernel compile time").
"""

from __future__ import annotations

import argparse
import time
from collections import Counter, defaultdict

T_START, C_START = time.perf_counter(), time.process_time()

from numba.core import event  # noqa: E402  (after the clock starts: its import is part of the cost)

RECORDS: list = []  # (qualname, module, wall s, cpu s, compiles still open when it ended, own cpu s, argument types)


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
                (f.__qualname__, f.__module__, time.perf_counter() - t0, cpu, len(self.open), cpu - children, key[1])
            )


STAGE_CPU: dict = defaultdict(float)  # stage -> CPU s of its own (nested stages excluded)
STAGE_CALLS: Counter = Counter()
LIBRARY_CPU: dict = defaultdict(lambda: defaultdict(float))  # library name -> LLVM stage -> CPU s
_NESTED: list = []  # CPU taken by the stages nested in each open one


def _time_stage(owner, name: str, stage: str, per_library: bool = False) -> None:
    """Wrap owner.name so that its CPU time (minus that of the wrapped stages it calls) counts as stage."""
    orig = getattr(owner, name)

    def timed(*args, **kwargs):
        c0 = time.process_time()
        _NESTED.append(0.0)
        try:
            return orig(*args, **kwargs)
        finally:
            nested = _NESTED.pop()
            cpu = time.process_time() - c0
            STAGE_CPU[stage] += cpu - nested
            STAGE_CALLS[stage] += 1
            if _NESTED:
                _NESTED[-1] += cpu
            if per_library:
                LIBRARY_CPU[args[0].name][stage] += cpu - nested

    setattr(owner, name, timed)


def _time_stages() -> None:
    from numba.core import base, caching, codegen, compiler, typed_passes, untyped_passes

    _time_stage(compiler, "compile_extra", "compiler pipeline (untyped passes, rest)")
    _time_stage(untyped_passes.InlineInlinables, "run_pass", "inline='always' (numba IR)")
    _time_stage(typed_passes.NopythonTypeInference, "run_pass", "typing")
    _time_stage(typed_passes.NativeLowering, "run_pass", "lowering (numba IR -> LLVM IR)")
    _time_stage(codegen.CPUCodeLibrary, "add_ir_module", "LLVM IR parse, verify, link")
    _time_stage(codegen.CPUCodeLibrary, "_optimize_functions", "LLVM function passes", True)
    _time_stage(codegen.CPUCodeLibrary, "_optimize_final_module", "LLVM module passes", True)
    _time_stage(codegen.JITCodeLibrary, "_finalize_specific", "LLVM machine code", True)
    _time_stage(codegen.CPUCodeLibrary, "finalize", "LLVM finalize (rest)", True)
    _time_stage(caching.Cache, "save_overload", "cache save")
    _time_stage(caching.Cache, "load_overload", "cache load")
    _time_stage(base.BaseContext, "refresh", "target refresh")


def _print_stages() -> None:
    print("stages (own CPU s, calls):")
    for stage, cpu in sorted(STAGE_CPU.items(), key=lambda kv: -kv[1]):
        print(f"  {stage:42s} {cpu:6.1f}  {STAGE_CALLS[stage]:5d}")
    print(f"  {'sum':42s} {sum(STAGE_CPU.values()):6.1f}")
    llvm = sorted(LIBRARY_CPU.items(), key=lambda kv: -sum(kv[1].values()))
    print(f"LLVM CPU s per library ({len(llvm)} libraries; module passes, machine code, function passes):")
    for lib, d in llvm[:12]:
        mod, mc, fn = d["LLVM module passes"], d["LLVM machine code"], d["LLVM function passes"]
        print(f"  {sum(d.values()):5.1f}  {mod:4.1f} {mc:4.1f} {fn:4.1f}  {lib[:90]}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dynamics", default="integrator")
    ap.add_argument("--method", default="critic")
    ap.add_argument("--stages", action="store_true", help="also time numba's stages and the LLVM work per library")
    ap.add_argument(
        "--events", action="store_true", help="also list every compile: own CPU s, function, argument types"
    )
    a = ap.parse_args()
    if a.stages:
        _time_stages()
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
    for name, mod, *_, c_own, _args in RECORDS:
        own[f"{mod}.{name}"] += c_own
    print(
        "own cpu s:",
        ", ".join(f"{k.rsplit('.', 1)[-1]} {v:.1f}" for k, v in sorted(own.items(), key=lambda kv: -kv[1])[:14]),
    )
    print("specialisations per function:", Counter(f"{m}.{n}" for n, m, *_ in RECORDS).most_common(8))
    loop = getattr(kernel, "run_kept", kernel.run)  # (kernel.run was the compiled entry before round 6)
    for sig in loop.signatures:
        timers = (loop.get_metadata(sig) or {}).get("timers", {})  # None when loaded from the cache
        print(f"kernel.{loop.__name__} timers (s):", {k: round(v, 1) for k, v in timers.items()})
    if a.stages:
        _print_stages()
    if a.events:
        print("compiles (own CPU s, function, argument types), in the order they ended:")
        for name, mod, _w, _c, _open, c_own, args in RECORDS:
            print(f"  {c_own:5.2f}  {mod}.{name}  {args[:300]}")


if __name__ == "__main__":
    main()
