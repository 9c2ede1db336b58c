"""How the compiled kernel is compiled: ``@njit``, ``@njit(inline="always")``, ``@by_variant``, ``@compiled_only``.

``cache=True``: numba's cache next to the sources (or in NUMBA_CACHE_DIR) so that only the first import after a
change compiles; "a change" is any change of the function's file or of a module of core/ (``_PackageCache``: numba's
own check looks at the function's file only). ``error_model="numpy"``: a float division by zero gives inf/nan, which
the loop's finite checks report as NONFINITE, instead of raising ZeroDivisionError. Besides that, the raise paths it
removes were what kept numba's reference-count pruning from removing about eight NRT_incref/NRT_decref calls per
robot per control step in the per-robot loops (measured with perf on the unicycle N = 1000 loop: 3.7 % of the loop's
samples before, under 1 % after; docs/performance.md). ``no_cfunc_wrapper=True``: numba would also build a C-callable
wrapper of every compiled function (for ``cfunc``-style calls and first-class function values, which nothing here
uses); skipping it is one function less per dispatcher and overload to lower, optimise and emit in the first compile.

``by_variant``: compile-time specialisation. A NamedTuple class with a ``variant`` class attribute (the kernel's
``Params`` subclasses, one per robot model, critic form, obstacle and guard use) is a type of its own to numba, so every
compiled function taking it gets one specialisation per class; a ``by_variant`` function lets that choice reach
the code: numba compiles, for each class of its first argument, the implementation ``choose(variant)`` returns.
An implementation that is a closure over the variant's values (free variables are constants to numba) has the other
variants' branches pruned before typing, so they cost no compile time; a large body should be the closure itself,
not an ``inline="always"`` function given the values as arguments: numba's inliner copies a callee's IR before
the caller's constants can prune it, and the copy is what costs (docs/performance.md, "Kernel compile time").
"""

from __future__ import annotations

import functools
import hashlib
import inspect
from pathlib import Path
from typing import Any, Callable

import numba as nb
from numba.core.caching import FunctionCache, IndexDataCacheFile
from numba.core.errors import NumbaTypeError
from numba.extending import overload

_CORE = Path(__file__).resolve().parent  # every compiled function may inline code of any module here


@functools.lru_cache(maxsize=None)
def _source_stamp(own_file: str) -> bytes:
    """The freshness stamp of a cached function: a hash of its own file and of every module of core/, whose
    compiled functions it may inline. numba's own stamp hashes the function's file alone, so editing, e.g.,
    obstacles.py left the cached kernel.run (which inlines it) stale in a source tree."""
    h = hashlib.sha256()
    for path in sorted({Path(own_file).resolve(), *_CORE.glob("*.py")}):
        h.update(str(path.name).encode())
        h.update(path.read_bytes())
    return h.digest()


class _PackageCache(FunctionCache):
    """numba's on-disk function cache, invalidated by any change of the sources it may depend on."""

    def __init__(self, py_func):
        super().__init__(py_func)
        self._cache_file = IndexDataCacheFile(
            cache_path=self._cache_path,
            filename_base=self._impl.filename_base,
            source_stamp=(self._cache_file._source_stamp, _source_stamp(inspect.getfile(py_func))),
        )


def _njit(fn=None, **options):
    def decorate(f):
        dispatcher = nb.njit(**{"cache": True, "error_model": "numpy", "no_cfunc_wrapper": True, **options})(f)
        if dispatcher._cache is not None and options.get("cache", True):
            dispatcher._cache = _PackageCache(dispatcher.py_func)
        return dispatcher

    return decorate if fn is None else decorate(fn)


# typed Any: the type checker sees the decorated functions as plain callables (numba's Dispatcher stubs do not
# describe calling or indexing them)
njit: Any = _njit


_OVERLOAD_OPTIONS: Any = {"error_model": "numpy", "no_cfunc_wrapper": True}  # (numba's stub types omit the latter)


def by_variant(choose: Callable[[tuple], Callable]) -> Callable[[Callable], Callable]:
    """Decorator of a function for compiled code whose first argument is a variant NamedTuple (see the module
    docstring): in compiled code, numba calls ``choose(type(first).variant)``'s implementation (compiled with
    ``njit``'s error model; it becomes part of its caller, which numba's cache stores). Python calls run the
    decorated function's own body."""

    def decorate(fn: Callable) -> Callable:
        def typing(first, *rest):
            variant = getattr(getattr(first, "instance_class", None), "variant", None)
            if variant is None:
                raise NumbaTypeError(
                    f"{fn.__name__}: got a first argument of type {first}, expected a NamedTuple class with a "
                    "'variant' attribute (kernel.params() builds one)"
                )
            return choose(variant)

        overload(fn, jit_options=_OVERLOAD_OPTIONS, strict=False)(typing)
        return fn

    return decorate


def compiled_only(fn: Callable) -> Callable:
    """Decorator of a function that only compiled code calls: numba compiles ``fn`` there (``njit``'s error model,
    once per argument types; it becomes part of its caller, which numba's cache stores) without the CPython wrapper
    a dispatcher builds, whose unboxing of every NamedTuple argument (Params alone holds ~20 arrays) is lowered,
    optimised and emitted in the first compile for nothing. A Python call raises TypeError."""

    @functools.wraps(fn)
    def stub(*args, **kwargs):
        raise TypeError(f"{fn.__module__}.{fn.__name__} runs in compiled code only")

    overload(stub, jit_options=_OVERLOAD_OPTIONS, strict=False)(lambda *args: fn)
    return stub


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
