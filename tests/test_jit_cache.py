"""numba's on-disk cache is refreshed by a change of any module the compiled code may inline (core/), not only of
the function's own file, and lives in the user's cache directory keyed on the sources, so that it survives a
reinstall (mj_saferl.core.jit._PackageCache)."""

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
from mj_saferl.core import jit
print(f._cache.cache_path)
print(jit.cache_root())
"""


def _run_probe(root: Path, **env_vars) -> tuple[int, int, str, str]:
    env = {**os.environ, "PYTHONPATH": str(root), **env_vars}
    env.pop("NUMBA_CACHE_DIR", None)
    env.update(env_vars)
    # cwd: python -c puts it first on sys.path; the copy must be what is imported
    out = subprocess.run(
        [sys.executable, "-c", PROBE % str(root)], env=env, cwd=root, capture_output=True, text=True, check=True
    )
    assert out.stderr.strip() == "", out.stderr
    counts, path, cache_root = out.stdout.splitlines()
    hits, misses = map(int, counts.split())
    return hits, misses, path, cache_root


def _probe(root: Path) -> tuple[int, int]:
    return _run_probe(root, NUMBA_CACHE_DIR=str(root / "cache"))[:2]


def test_editing_an_inlined_module_recompiles_its_callers(tmp_path):
    pkg = Path(mj_saferl.__file__).parent
    shutil.copytree(pkg, tmp_path / "mj_saferl", ignore=shutil.ignore_patterns("__pycache__"))
    assert _probe(tmp_path) == (0, 1)  # first run: compiled
    assert _probe(tmp_path) == (1, 0)  # unchanged: loaded from the cache
    obstacles = tmp_path / "mj_saferl" / "core" / "obstacles.py"
    obstacles.write_text(obstacles.read_text() + "\n# an edit of the inlined module only\n")
    assert _probe(tmp_path) == (0, 1)  # numba's own stamp (roadmap.py alone) would have loaded the stale code
    assert _probe(tmp_path) == (1, 0)


def test_the_cache_is_in_the_user_cache_directory_and_survives_a_reinstall(tmp_path):
    pkg = Path(mj_saferl.__file__).parent
    home = tmp_path / "home"  # the user's cache directory is under it (XDG_CACHE_HOME; HOME elsewhere)
    env = {"HOME": str(home), "XDG_CACHE_HOME": str(home / ".cache")}
    first, second = tmp_path / "site-a", tmp_path / "site-b"
    shutil.copytree(pkg, first / "mj_saferl", ignore=shutil.ignore_patterns("__pycache__"))
    hits, misses, path, root = _run_probe(first, **env)
    assert (hits, misses) == (0, 1)
    assert Path(path).is_relative_to(root) and Path(root).is_relative_to(home), (path, root)
    assert list(Path(path).glob("roadmap._sees-*.nbi")), sorted(p.name for p in Path(path).iterdir())
    assert not list((first / "mj_saferl" / "core").glob("__pycache__/*.nbi"))  # nothing beside the sources
    # a reinstall: the same sources at another path, the first install's files gone
    shutil.copytree(first / "mj_saferl", second / "mj_saferl")
    shutil.rmtree(first)
    assert _run_probe(second, **env)[:3] == (1, 0, path)
    # other sources (an edit of core/): another folder, compiled again
    core = second / "mj_saferl" / "core"
    (core / "obstacles.py").write_text((core / "obstacles.py").read_text() + "\n# an edit\n")
    hits, misses, other, _ = _run_probe(second, **env)
    assert (hits, misses) == (0, 1) and other != path
