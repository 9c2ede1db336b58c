"""What keeps the kernel's first compile small (docs/performance.md, "Kernel compile time"): no array-to-array slice
assignment in compiled code (numba compiles its shape-mismatch message, string formatting included: ~40 extra
compiled functions), and the functions only compiled code calls built without a CPython wrapper."""

from __future__ import annotations

import ast
import inspect
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import mj_saferl
from mj_saferl.core import guard_step, jit, kernel, obstacles

COMPILED_MODULES = (kernel, obstacles, guard_step)
DECORATORS = {"njit", "compiled_only"}


def _compiled_functions(module):
    """(name, ast node) of every function of module decorated with njit / compiled_only, closures included."""
    tree = ast.parse(inspect.getsource(module))
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef):
            for d in node.decorator_list:
                target = d.func if isinstance(d, ast.Call) else d
                if isinstance(target, ast.Name) and target.id in DECORATORS:
                    yield node.name, node


def _is_constant(value) -> bool:
    """A scalar fill (x[:] = 0.0, x[:] = np.nan): numba's scalar slice fill has no shape check."""
    if isinstance(value, ast.UnaryOp):
        value = value.operand
    if isinstance(value, ast.Constant):
        return True
    return isinstance(value, ast.Attribute) and isinstance(value.value, ast.Name) and value.value.id == "np"


def _slice_copies(fn_node):
    for node in ast.walk(fn_node):
        if isinstance(node, ast.Assign):
            for target in node.targets:
                if isinstance(target, ast.Subscript) and any(isinstance(s, ast.Slice) for s in ast.walk(target.slice)):
                    if not _is_constant(node.value):
                        yield node.lineno


def test_no_array_to_array_slice_assignment_in_compiled_code():
    found = []
    for module in COMPILED_MODULES:
        for name, node in _compiled_functions(module):
            found += [f"{module.__name__}.{name} line {line}" for line in _slice_copies(node)]
    assert found == [], f"slice copies in compiled code (write an element loop, e.g. kernel._copy_rows): {found}"


def test_the_check_sees_a_slice_copy():
    src = "@njit\ndef f(a, b):\n    a[:] = b\n    a[:] = 0.0\n    a[:] = -np.inf\n"
    (name, node), *_ = [(n.name, n) for n in ast.walk(ast.parse(src)) if isinstance(n, ast.FunctionDef)]
    assert list(_slice_copies(node)) == [3]


def test_compiled_only_functions_refuse_python_calls():
    for fn in (kernel._log, kernel._read_and_arrive, kernel._grid_scan):
        assert not hasattr(fn, "py_func")  # not a numba dispatcher: no CPython wrapper is compiled
        with pytest.raises(TypeError, match=f"{fn.__name__} runs in compiled code only"):
            fn(np.zeros(1))


def test_a_compiled_only_function_runs_in_compiled_code():
    @jit.compiled_only
    def twice(x):
        return 2.0 * x

    @jit.njit(cache=False)
    def caller(x):
        return twice(x) + 1.0

    assert caller(3.0) == 7.0
    with pytest.raises(TypeError):
        twice(3.0)


# the compiled function names of a cold compile of the default episode, one per line
COLD = """
from numba.core import event
names = []
class L(event.Listener):
    def on_start(self, ev):
        f = ev.data["dispatcher"].py_func
        names.append(f"{f.__module__}.{f.__qualname__}")  # (numba's structref constructor: module None)
    def on_end(self, ev):
        pass
event.register("numba:compile", L())
import mj_saferl
import sys
cfg = mj_saferl.resolve(robots=3, duration=0.1, dynamics=sys.argv[1])
assert cfg.method == "critic-sat" and cfg.guard, (cfg.method, cfg.guard)  # the default configuration
mj_saferl.run_episode(cfg, progress=False)
print("\\n".join(names))
"""


@pytest.mark.slow
@pytest.mark.parametrize("dynamics", ["integrator", "unicycle"])
def test_the_default_cold_compile_builds_no_error_message_strings(tmp_path, dynamics):
    """A cold compile (empty cache) of the default episode (critic-sat with the guard): no numba string formatting
    among what it compiles, and at most 50 compiled functions."""
    root = Path(mj_saferl.__file__).parent.parent
    env = {**os.environ, "PYTHONPATH": str(root), "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    out = subprocess.run([sys.executable, "-c", COLD, dynamics], env=env, capture_output=True, text=True, check=True)
    names = out.stdout.split()
    assert "mj_saferl.core.kernel.run_kept" in names
    strings = [n for n in names if "unicode" in n or "shape_context" in n or "repr" in n]
    assert strings == [], strings
    assert len(names) <= 50, f"{len(names)} compiled functions (51 in round 6 before its cuts): {names}"
