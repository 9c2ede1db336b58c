"""The one way the compiled kernel is compiled: ``@njit`` and ``@njit(inline="always")``.

``cache=True``: numba's cache next to the sources (or in NUMBA_CACHE_DIR) so that only the first import
after a change compiles. ``error_model="numpy"``: a float division by zero gives inf/nan, which the loop's
finite checks report as NONFINITE, instead of raising ZeroDivisionError. Besides that, the raise paths it
removes were what kept numba's reference-count pruning from removing about eight NRT_incref/NRT_decref
calls per robot per control step in the per-robot loops (measured with perf on the unicycle N = 1000
loop: 3.7 % of the loop's samples before, under 1 % after; docs/performance.md).
"""

from __future__ import annotations

import functools
from typing import Any

import numba as nb

# typed Any: the type checker sees the decorated functions as plain callables (numba's Dispatcher stubs do not
# describe calling or indexing them)
njit: Any = functools.partial(nb.njit, cache=True, error_model="numpy")


def entry_point(dispatcher, *args):
    """The compiled function of a numba dispatcher for these arguments' types, to call without numba's
    per-call type dispatch (measured ~20 µs for ``kernel.critic_step``'s four structs, more than its
    work at N = 100): for Python code that calls the same kernel function with the same arrays every
    step. Falls back to the dispatcher itself."""
    try:
        sig = tuple(dispatcher.typeof_pyval(a) for a in args)
        if sig not in dispatcher.overloads:
            dispatcher.compile(sig)
        return dispatcher.overloads[sig].entry_point
    except Exception:  # any numba internals that differ: the ordinary (slower) call is still right
        return dispatcher
