"""The README as a user reads it: every mj_saferl name it mentions imports, and its Python snippets run as
written, each as its own script, in order, in one fresh directory (later snippets use earlier runs); the
examples/ extensions run as documented in CONTRIBUTING.md."""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()
SNIPPETS = re.findall(r"```python\n(.*?)```", README, flags=re.S)
SLOW = {0, 3, 4}  # a 20 s unicycle episode; a video, a campaign and a comparison; a whole env episode


def _env(extra=()):
    return {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(ROOT), *map(str, extra), os.environ.get("PYTHONPATH", "")]),
    }


def test_every_mj_saferl_name_in_the_readme_imports(import_dotted):
    names = set(re.findall(r"\bmj_saferl(?:\.[A-Za-z_]\w*)+", README))
    names |= {
        f"{m}.{n.strip()}"
        for m, ns in re.findall(r"from (mj_saferl[\w.]*) import ([\w, ]+)", README)
        for n in ns.split(",")
    }
    assert len(names) > 10
    for name in sorted(names):
        try:
            import_dotted(name)
        except LookupError as exc:
            pytest.fail(f"README names {name}: {exc}")


def test_readme_has_the_snippets_this_test_knows():
    assert len(SNIPPETS) == 5


@pytest.mark.parametrize(
    "k", [pytest.param(k, marks=pytest.mark.slow) if k in SLOW else k for k in range(len(SNIPPETS))]
)
def test_readme_snippet_runs_as_a_script(k, tmp_path_factory):
    d = tmp_path_factory.getbasetemp() / "readme"  # one directory for all: snippet 5 renders snippet 1's run
    d.mkdir(exist_ok=True)
    f = d / f"snippet{k + 1}.py"
    f.write_text(SNIPPETS[k])
    r = subprocess.run([sys.executable, f.name], cwd=d, env=_env(), capture_output=True, text=True, timeout=1800)
    assert r.returncode == 0, f"README snippet {k + 1} failed:\n{SNIPPETS[k]}\n{r.stderr[-3000:]}"


@pytest.mark.slow
def test_examples_extend_runs(tmp_path):
    r = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "extend.py"), str(tmp_path / "ext")],
        cwd=tmp_path,
        env=_env([ROOT / "examples"]),
        capture_output=True,
        text=True,
        timeout=1800,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    assert "'userext.brake:Brake/s1', 'ok'" in r.stdout and (tmp_path / "ext" / "drifter" / "video.mp4").is_file()
