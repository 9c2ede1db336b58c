"""How the compiled kernel is compiled: ``@njit``, ``@njit(inline="always")``, ``@by_variant``, ``@compiled_only``.

``cache=True``: numba's cache, so that only the first run after a change compiles; "a change" is any change of the
function's file or of a module of core/ (``_PackageCache``: numba's own check looks at the function's file only). The
cache lives in the user's cache directory (``cache_root()``: ``$XDG_CACHE_HOME/mj_saferl`` or ``~/.cache/mj_saferl`` on
Linux), in a folder named after a hash of those sources, so that it survives a reinstall of the same sources
(numba's default, ``__pycache__`` next to the source, goes with the installed files); NUMBA_CACHE_DIR, if set, wins
(numba's own rule). Clear it with ``rm -rf ~/.cache/mj_saferl`` (one folder per source version: older versions'
folders are never read again). Saving an entry holds a file lock, so that processes compiling different
specialisations at once cannot give one of them the other's code (numba names data files by entry count).

``error_model="numpy"``: a float division by zero gives inf/nan, which the loop's finite checks report as NONFINITE,
instead of raising ZeroDivisionError. Besides that, the raise paths it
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

import contextlib
import functools
import hashlib
import inspect
import os
from pathlib import Path
from typing import Any, Callable

import numba as nb
from numba.core.caching import (
    CompileResultCacheImpl,
    FunctionCache,
    IndexDataCacheFile,
    UserProvidedCacheLocator,
    _CacheLocator,
    _SourceFileBackedLocatorMixin,
)
from numba.core.errors import NumbaTypeError
from numba.extending import overload
from numba.misc.appdirs import AppDirs

try:
    import fcntl
except ImportError:  # not POSIX: saves without the lock, as numba itself does
    fcntl = None  # type: ignore[assignment]

_CORE = Path(__file__).resolve().parent  # every compiled function may inline code of any module here
_PACKAGE = _CORE.parent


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


def cache_root() -> Path:
    """Where numba's cache of this package lives unless NUMBA_CACHE_DIR is set: the user's cache directory for
    mj_saferl (Linux: $XDG_CACHE_HOME/mj_saferl, else ~/.cache/mj_saferl), one folder per source version in it."""
    return Path(AppDirs(appname="mj_saferl", appauthor=False).user_cache_dir)


class _SourceKeyedLocator(_SourceFileBackedLocatorMixin, _CacheLocator):
    """cache_root() / (hash of the sources, _source_stamp) / the file's folder in the package: the same sources
    installed anywhere find the same folder. numba falls back to its own locators when it is not writable."""

    def __init__(self, py_func, py_file):
        self._py_file = py_file
        self._lineno = py_func.__code__.co_firstlineno
        folder = Path(py_file).resolve().parent
        sub = folder.relative_to(_PACKAGE) if folder.is_relative_to(_PACKAGE) else Path(folder.name)
        self._cache_path = str(cache_root() / _source_stamp(py_file).hex()[:16] / sub)

    def get_cache_path(self):
        return self._cache_path


class _PackageCacheImpl(CompileResultCacheImpl):
    _locator_classes = [UserProvidedCacheLocator, _SourceKeyedLocator, *CompileResultCacheImpl._locator_classes[1:]]


class _PackageCache(FunctionCache):
    """numba's on-disk function cache, in the user's cache directory, invalidated by any change of the sources it
    may depend on; saves under a file lock."""

    _impl_class = _PackageCacheImpl

    def __init__(self, py_func):
        super().__init__(py_func)
        self._cache_file = IndexDataCacheFile(
            cache_path=self._cache_path,
            filename_base=self._impl.filename_base,
            source_stamp=(self._cache_file._source_stamp, _source_stamp(inspect.getfile(py_func))),
        )

    def _save_overload(self, sig, data):
        # numba reads the index, picks the first free data file name and writes both: two processes saving at once
        # could pick the same name for different signatures. The lock makes read-pick-write one step.
        with self._locked():
            super()._save_overload(sig, data)

    @contextlib.contextmanager
    def _locked(self):
        if fcntl is None:
            yield
            return
        self._impl.locator.ensure_cache_path()
        fd = os.open(os.path.join(self._cache_path, self._impl.filename_base + ".lock"), os.O_RDWR | os.O_CREAT)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
            yield
        finally:
            os.close(fd)  # (releases the lock)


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


@_njit(inline="always")
def zeroed(a):
    """a, every element set to 0: ``zeroed(np.empty(shape, dtype))`` in compiled code instead of ``np.zeros(shape,
    dtype)``, which numba compiles as two more functions (its np.zeros and the zero fill) per shape type and dtype
    in the first compile (six of the default episode's functions, docs/performance.md "Kernel compile time")."""
    a[:] = 0
    return a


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
