"""The one way the compiled kernel is compiled: ``@njit`` and ``@njit(inline="always")``.

``cache=True``: numba's cache next to the sources (or in NUMBA_CACHE_DIR) so that only the first import
after a change compiles. ``error_model="numpy"``: a float division by zero gives inf/nan, which the loop's
finite checks report as NONFINITE, instead of raising ZeroDivisionError. Besides that, the raise paths it
removes were what kept numba's reference-count pruning from removing about eight NRT_incref/NRT_decref
calls per robot per control step in the per-robot loops (measured with perf on the unicycle N = 1000
loop: 3.7 % of the loop's samples before, 0.7 % after; docs/performance.md).
"""

from __future__ import annotations

import functools

import numba as nb

njit = functools.partial(nb.njit, cache=True, error_model="numpy")
