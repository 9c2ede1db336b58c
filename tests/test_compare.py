import csv
import math

import pytest

from mj_saferl import cli
from mj_saferl.experiments.campaign import read_results
from mj_saferl.experiments.compare import MANIFEST, PLOTS, REPORT, WALL_COLUMNS, columns, run_compare, run_compare_task
from mj_saferl.experiments.metrics import METRIC_COLUMNS

METHODS = ["critic", "potential-optimal"]
ARGV = [
    "compare",
    "--methods",
    ",".join(METHODS),
    "--scenarios",
    "paper",
    "--robots",
    "3",
    "--dynamics",
    "integrator",
    "--seeds",
    "2",
    "--set",
    "duration=3.0",
    "--no-progress",
]
KW = dict(
    methods=METHODS,
    scenarios=["paper"],
    robots=[3],
    dynamics=["integrator"],
    seeds=2,
    overrides={"duration": 3.0},
    progress=False,
)
IDS = {f"{m}/integrator/paper/N3/s{s}" for m in METHODS for s in (0, 1)}


def comparable(rows):
    """Rows without the wall-time columns, NaN made equal to itself, sorted by id."""

    def norm(v):
        return "nan" if isinstance(v, float) and math.isnan(v) else v

    return sorted(({k: norm(v) for k, v in r.items() if k not in WALL_COLUMNS} for r in rows), key=lambda r: r["id"])


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The tiny comparison, uninterrupted, through the CLI with 2 worker processes."""
    out = tmp_path_factory.mktemp("compare") / "ref"
    assert cli.main(ARGV + ["--workers", "2", "--out", str(out)]) == 0
    return out


def test_compare_writes_results_report_and_plots(reference):
    with (reference / "results.csv").open() as fh:
        header = next(csv.reader(fh))
    assert header == list(columns())
    assert {"method", "scenario", *METRIC_COLUMNS} <= set(header)
    rows = read_results(reference, columns())
    assert {r["id"] for r in rows} == IDS
    assert all(r["error"] == "" for r in rows), [r["error"] for r in rows]
    assert {(r["method"], r["scenario"], r["robots"], r["dynamics"]) for r in rows} == {
        (m, "paper", 3, "integrator") for m in METHODS
    }
    assert all(isinstance(r["success"], bool) and r["min_distance"] > 0 for r in rows)
    report = (reference / REPORT).read_text()
    assert "Command: `mj-saferl compare --methods critic,potential-optimal" in report
    assert "vmax = 1.0" in report and "turn_rate_max = 4" in report and "mean ± sample std" in report
    assert "## integrator, N = 3, paper" in report and "| | critic | potential-optimal |" in report
    for label in ("success", "violations", "deadlocks", "errors", "makespan", "min_distance"):
        assert f"| {label} |" in report
    for png in PLOTS:
        assert (reference / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


CALLS = []


def counting(task):
    CALLS.append(task.id)
    return run_compare_task(task)


def interrupting(task):
    CALLS.append(task.id)
    if len(CALLS) == 2:  # after the first row is written
        raise KeyboardInterrupt
    return run_compare_task(task)


def test_rerun_skips_everything(reference):
    CALLS.clear()
    res, _ = run_compare(**KW, out=reference, workers=1, runner=counting)
    assert CALLS == [] and res.ran == [] and set(res.skipped) == IDS


def test_interrupted_then_resumed_equals_uninterrupted(tmp_path, reference):
    CALLS.clear()
    with pytest.raises(KeyboardInterrupt):
        run_compare(**KW, out=tmp_path, workers=1, runner=interrupting)
    assert len(read_results(tmp_path, columns())) == 1
    CALLS.clear()
    res, _ = run_compare(**KW, out=tmp_path, workers=1, runner=counting)
    assert len(CALLS) == 3 and len(res.skipped) == 1
    assert comparable(res.rows) == comparable(read_results(reference, columns()))


@pytest.mark.parametrize(
    "extra, expect",
    [
        (
            ["--methods", "critic,orcaa"],
            "--methods: got 'orcaa', expected one of ['cbf', 'critic', 'critic+guard', 'critic-sat', 'orca'",
        ),
        (
            ["--scenarios", "paper,foo"],
            "--scenarios: got 'foo', expected one of ['antipodal', 'blocks', 'corridor', 'crossing'",
        ),
        (["--dynamics", "bicycle"], "--dynamics: got 'bicycle', expected one of ['integrator', 'unicycle']"),
        (["--set", "robts=3"], "unknown key 'robts' (did you mean 'robots'?)"),
        (["--set", "alpha=-1"], "alpha: got -1.0, expected > 0"),
        (["--robots", "3,x"], "--robots: got '3,x'"),
        (["--seeds", "0"], "--seeds: got 0"),
        (["--methods", "critic,critic"], "--methods: got 'critic' twice"),
        (["--address", "auto"], "--address: got 'auto' with --backend local"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, extra, expect):
    out = tmp_path / "new"
    argv = ARGV + ["--out", str(out)]
    for i in range(0, len(extra), 2):  # replace a flag's value, or add it
        if extra[i] in argv and extra[i] != "--set":
            argv[argv.index(extra[i]) + 1] = extra[i + 1]
        else:
            argv += extra[i : i + 2]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("mj-saferl: error: ") and err.count("\n") == 1 and expect in err, err
    assert not out.exists()


def test_incompatible_out_dir_is_refused(tmp_path, reference, capsys):
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("not a comparison")
    assert cli.main(ARGV + ["--out", str(other)]) == 2
    assert f"has no {MANIFEST}" in capsys.readouterr().err
    argv = [a if a != "duration=3.0" else "duration=2.0" for a in ARGV]
    assert cli.main(argv + ["--out", str(reference)]) == 2
    assert "expected the same settings to resume" in capsys.readouterr().err
    assert len(read_results(reference, columns())) == len(IDS)


def test_tasks_ids_and_common_settings():
    from mj_saferl.experiments.compare import compare_tasks

    ts = compare_tasks(
        ["critic", "orca"], ["paper"], [3, 10], ["integrator", "unicycle"], [0, 1], overrides={"duration": 2.0}
    )
    assert len(ts) == len({t.id for t in ts}) == 16 and ts[0].id == "critic/integrator/paper/N3/s0"
    assert ts[0].cell == "critic/integrator/paper/N3"
    uni = [t.config for t in ts if t.config["dynamics"] == "unicycle"]
    integ = [t.config for t in ts if t.config["dynamics"] == "integrator"]
    assert all(c["vmax"] == 1.0 and c["stop_on_violation"] is False and c["duration"] == 2.0 for c in uni + integ)
    assert all(c["turn_rate_max"] == 4.0 for c in uni) and not any("turn_rate_max" in c for c in integ)
    over = compare_tasks(["cbf"], ["paper"], [3], ["unicycle"], [0], overrides={"turn_rate_max": 2.0, "vmax": 0.5})
    assert over[0].config["turn_rate_max"] == 2.0 and over[0].config["vmax"] == 0.5


def test_every_method_runs_on_both_dynamics(tmp_path):
    pytest.importorskip("pyrvo")
    pytest.importorskip("clarabel")
    methods = ["critic", "potential-optimal", "orca", "cbf"]
    # the antipodal swap: every method has to deal with the others (alone, they all drive straight at vmax)
    res, report = run_compare(
        methods,
        ["antipodal"],
        [3],
        ["integrator", "unicycle"],
        seeds=1,
        overrides={"duration": 6.0},
        out=tmp_path,
        workers=2,
        progress=False,
    )
    assert len(res.rows) == 8 and all(r["error"] == "" for r in res.rows), [r["error"] for r in res.rows]
    for d in ("integrator", "unicycle"):  # four different controllers, not one under four names
        assert len({(r["path_length"], r["min_distance"]) for r in res.rows if r["dynamics"] == d}) == 4
    assert "| | critic | potential-optimal | orca | cbf |" in report.read_text()


def failing(task):
    CALLS.append(task.id)
    raise RuntimeError("transient")


def test_errors_are_rows_and_retry_errors_reruns_them(tmp_path):
    kw = {**KW, "methods": ["critic"], "seeds": 1}
    CALLS.clear()
    res, report = run_compare(**kw, out=tmp_path, workers=1, runner=failing)
    assert res.rows[0]["error"] == "RuntimeError: transient" and "`RuntimeError: transient`" in report.read_text()
    CALLS.clear()
    run_compare(**kw, out=tmp_path, workers=1, runner=counting)
    assert CALLS == []  # an error row counts as done...
    res, _ = run_compare(**kw, out=tmp_path, workers=1, runner=counting, retry_errors=True)
    assert CALLS == ["critic/integrator/paper/N3/s0"] and res.rows[0]["error"] == ""  # ...unless retried
