"""Issue 14, part 3: a CLI that says what it is doing."""

import ast
import io
import json
from pathlib import Path

import numba
import numpy as np
import pytest

import mj_saferl
from mj_saferl import cli
from mj_saferl.config import ConfigError, resolve
from mj_saferl.core.compiled import ensure_compiled
from mj_saferl.experiments.episode import run_episode


def test_version(capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(["--version"])
    assert e.value.code == 0 and capsys.readouterr().out.strip() == f"mj-saferl {mj_saferl.__version__}"


def test_run_help_shows_defaults_and_that_out_saves(capsys):
    with pytest.raises(SystemExit):
        cli.main(["run", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert "integrator 20 s, unicycle 100 s" in out
    assert "without --out nothing is saved" in out and "--method" in out and "--view" in out


def test_every_flag_has_help():
    tree = ast.parse(Path(cli.__file__).read_text())
    calls = [n for n in ast.walk(tree) if isinstance(n, ast.Call) and getattr(n.func, "attr", "") == "add_argument"]
    assert len(calls) > 30
    for c in calls:
        kw = {k.arg for k in c.keywords}
        action = next((k.value.value for k in c.keywords if k.arg == "action"), None)
        assert "help" in kw or action == "version", f"line {c.lineno}: add_argument without help"


def test_method_on_run(tmp_path, capsys):
    assert (
        cli.main(
            [
                "run",
                "--method",
                "potential-optimal",
                "--robots",
                "2",
                "--duration",
                "0.05",
                "--no-figures",
                "--out",
                str(tmp_path / "r"),
            ]
        )
        == 0
    )
    assert json.loads((tmp_path / "r" / "summary.json").read_text())["method"] == "potential-optimal"


def test_one_spelling_for_the_first_seed(monkeypatch, tmp_path):
    seen = {}

    def fake_compare(*a, seed_start, **kw):
        seen["seed_start"] = seed_start
        raise SystemExit(0)

    import mj_saferl.experiments.compare as compare

    monkeypatch.setattr(compare, "run_compare", fake_compare)
    for flag in ("--first-seed", "--seed-start"):  # the old spelling still works
        with pytest.raises(SystemExit):
            cli.main(["compare", "--methods", "critic", "--seeds", "1", flag, "7", "--out", str(tmp_path / "c")])
        assert seen.pop("seed_start") == 7


def test_compare_progress_bar_is_named_compare(monkeypatch, tmp_path):
    import mj_saferl.experiments.compare as compare

    labels = []

    def fake_campaign(tasks, out, **kw):
        labels.append(kw.get("label"))
        raise SystemExit(0)

    monkeypatch.setattr(compare, "run_campaign", fake_campaign)
    with pytest.raises(SystemExit):
        compare.run_compare(["critic"], ["paper"], [2], ["integrator"], seeds=1, out=tmp_path / "c")
    assert labels == ["compare"]


def test_cell_names_and_rounding():
    assert cli.cell_name("unicycle", 10, "paper", "paper") == "unicycle-N10-paper"
    assert cli.cell_name("integrator", 10, "antipodal", "guard") == "integrator-N10-antipodal-guard"
    assert cli._round(0.58934567) == "0.5893" and cli._round(3) == 3 and cli._round("x") == "x"


def test_paper_preset_summary_note(tmp_path, capsys):
    assert "docs/reproduction.md" in cli._preset_note(resolve(preset="paper-integrator"))
    assert cli._preset_note(resolve()) is None
    assert (Path(__file__).parent.parent / cli.PAPER_PRESET_DOC).is_file()
    cli.main(["run", "--preset", "paper-integrator", "--robots", "2", "--duration", "0.05"])
    assert "the paper's own parameter set" in capsys.readouterr().out


def test_overwrite_wording_api_and_cli(tmp_path, capsys):
    d = tmp_path / "r"
    d.mkdir()
    (d / "x").write_text("")
    with pytest.raises(ConfigError, match=r"overwrite=True") as e:
        run_episode(resolve(robots=2, duration=0.05), out=d)
    assert "--overwrite" not in str(e.value)
    assert cli.main(["run", "--robots", "2", "--duration", "0.05", "--out", str(d)]) == 2
    err = capsys.readouterr().err
    assert "--overwrite" in err and "overwrite=True" not in err


def test_compile_notice_before_a_real_compile():
    @numba.njit(cache=False)
    def f(x):
        return x + 1

    s = io.StringIO()
    dt = ensure_compiled([(f, (np.zeros(3),))], stream=s)
    lines = s.getvalue().splitlines()
    assert len(lines) == 2 and "compiling the kernel" in lines[0] and "compiled in" in lines[1] and dt > 0
    s2 = io.StringIO()
    assert ensure_compiled([(f, (np.zeros(3),))], stream=s2) == 0.0 and s2.getvalue() == ""  # already compiled


def test_campaign_and_compare_print_an_estimate_first(tmp_path, capsys, monkeypatch):
    import types

    import mj_saferl.experiments.episode as episode
    from mj_saferl.experiments.estimate import estimate_seconds

    tasks = [{"id": f"s{s}", "cell": "c", "robots": 2, "duration": 1.0, "seed": s} for s in range(4)]
    one, cells = estimate_seconds(tasks[:1])  # a real calibration episode
    assert cells == 1 and one > 0
    # the arithmetic on a fixed calibration (0.2 s of wall per 0.5 s simulated, 0.1 s startup): no timing compared
    fake = types.SimpleNamespace(summary={"wall_seconds": 0.2, "sim_seconds": 0.5, "startup_seconds": 0.1})
    monkeypatch.setattr(episode, "run_episode", lambda cfg, progress=False, reuse=False: fake)
    four, cells = estimate_seconds(tasks)
    assert cells == 1 and four == pytest.approx(4 * (0.1 + 0.4 * 1.0))
    assert estimate_seconds(tasks, workers=2)[0] == pytest.approx(four / 2)
    monkeypatch.undo()
    assert (
        cli.main(
            [
                "campaign",
                "--robots",
                "2",
                "--seeds",
                "1",
                "--duration",
                "0.2",
                "--workers",
                "1",
                "--no-progress",
                "--out",
                str(tmp_path / "c"),
            ]
        )
        == 0
    )
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("campaign: 1 episodes on 1 worker, estimated ") and "episodes run" in out[1]
