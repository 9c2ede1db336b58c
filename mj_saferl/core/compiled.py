"""Compile the kernel before an episode's clock starts, and say so when it is a real compile (not numba's cache).

The first episode after installing (or after the kernel's source changed) compiles ``kernel.run`` with numba;
that takes tens of seconds on a small machine and used to happen silently inside the loop's wall time. Here it
happens up front, with a one-line notice on stderr, and its time counts as startup.
"""

from __future__ import annotations

import sys
import time

# the first compile of kernel.run_kept for one configuration variant (the defaults, critic-sat with the guard: 31 s of
# CPU for integrators, 27 s for unicycles, 2026-12-21 round 6 at load 5-7; ~28 and ~30 s expected at load 2-3 from
# round 5's figures there; docs/performance.md "Kernel compile time"): the figure the notice prints
COMPILE_ESTIMATE_S = 30


def _cached(dispatcher, sig) -> bool | None:
    """Whether numba's on-disk cache holds ``sig`` (None: cannot tell), from the cache's index alone: loading the
    overload here and again in ``compile`` cost ~0.2 s a process."""
    try:
        from numba.core.caching import NullCache

        cache = dispatcher._cache
        if isinstance(cache, NullCache):  # cache=False: every new signature is a real compile
            return False
        key = cache._index_key(sig, dispatcher.targetctx.codegen())
        return key in cache._cache_file._load_index()
    except Exception:
        return None


def ensure_compiled(calls, stream=None) -> float:
    """calls: (numba dispatcher, args) pairs, args a tuple or a function of no arguments returning one (called
    after the pairs before it are compiled: arguments that are results of compiled functions). Compile (or load
    from the cache) each one's specialisation for these arguments now, in order; print a notice before the first
    real compile. Returns the seconds it took."""
    stream = sys.stderr if stream is None else stream
    t0 = time.perf_counter()
    cold = done = False
    for fn, args in calls:
        sig = tuple(fn.typeof_pyval(a) for a in (args() if callable(args) else args))
        if sig in fn.overloads:
            continue
        if not cold and _cached(fn, sig) is False:
            cold = True
            print(
                f"mj-saferl: compiling the kernel for this configuration (once per version, ~{COMPILE_ESTIMATE_S} s)"
                " ...",
                file=stream,
                flush=True,
            )
        fn.compile(sig)
        done = True
    dt = time.perf_counter() - t0
    if cold:
        print(f"mj-saferl: kernel compiled in {dt:.1f} s (cached for the next runs)", file=stream, flush=True)
    return dt if done else 0.0
