"""numba's on-disk cache is refreshed by a change of any module the compiled code may inline (core/), not only of
the function's own file (mj_saferl.core.jit._PackageCache)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import mj_saferl

# roadmap._sees inlines obstacles._sd / _sw: a change of obstacles.py alone must recompile it
PROBE = """
import numpy as np
from mj_saferl.core import roadmap
f = roadmap._sees
f(np.zeros(0, np.int64), np.zeros((0, 6)), np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0), False, 0.0, 0.0, 1.0, 1.0)
assert roadmap.__file__.startswith(%r), roadmap.__file__
print(sum(f.stats.cache_hits.values()), sum(f.stats.cache_misses.values()))
"""


def _probe(root: Path) -> tuple[int, int]:
    env = {**os.environ, "PYTHONPATH": str(root), "NUMBA_CACHE_DIR": str(root / "cache")}
    # cwd: python -c puts it first on sys.path; the copy must be what is imported
    out = subprocess.run(
        [sys.executable, "-c", PROBE % str(root)], env=env, cwd=root, capture_output=True, text=True, check=True
    )
    assert out.stderr.strip() == "", out.stderr
    hits, misses = map(int, out.stdout.split())
    return hits, misses


def test_editing_an_inlined_module_recompiles_its_callers(tmp_path):
    pkg = Path(mj_saferl.__file__).parent
    shutil.copytree(pkg, tmp_path / "mj_saferl", ignore=shutil.ignore_patterns("__pycache__"))
    assert _probe(tmp_path) == (0, 1)  # first run: compiled
    assert _probe(tmp_path) == (1, 0)  # unchanged: loaded from the cache
    obstacles = tmp_path / "mj_saferl" / "core" / "obstacles.py"
    obstacles.write_text(obstacles.read_text() + "\n# an edit of the inlined module only\n")
    assert _probe(tmp_path) == (0, 1)  # numba's own stamp (roadmap.py alone) would have loaded the stale code
    assert _probe(tmp_path) == (1, 0)
