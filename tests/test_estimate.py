"""The duration estimate of campaign / compare (mj_saferl.experiments.estimate): its calibration, the rows it keeps,
and how close it comes to the default campaign's real run."""

import importlib.util
import time
from pathlib import Path

import pytest

from mj_saferl import cli
from mj_saferl.experiments import estimate
from mj_saferl.experiments.campaign import read_results, run_campaign, run_task

TINY = {"dynamics": "integrator", "duration": 0.5, "alpha": 10.0, "stabiliser_margin": 0.25}
TASKS = [
    {"id": f"{c}/s{s}", "cell": c, "robots": n, "seed": s, **TINY} for c, n in (("a", 3), ("b", 4)) for s in (0, 1)
]
# the factor within which the default campaign's estimate comes to its real run (docs/performance.md, "Campaign
# throughput")
DEFAULT_CAMPAIGN_FACTOR = 1.5


def _bench():
    path = Path(__file__).resolve().parents[1] / "scripts" / "bench_campaign.py"
    spec = importlib.util.spec_from_file_location("bench_campaign", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_a_cheap_cells_first_task_runs_in_full_and_the_campaign_keeps_its_row(tmp_path):
    calls = []

    def runner(task):
        calls.append(task.id)
        return run_task(task)

    est = estimate.calibrate(TASKS, runner)
    assert calls == ["a/s0", "b/s0"] and sorted(est.rows) == ["a/s0", "b/s0"]
    assert est.cells == 2 and est.full == 2 and 0 < est.remaining < est.seconds
    res = run_campaign(TASKS, tmp_path / "c", workers=1, progress=False, runner=runner, done_rows=est.rows)
    assert calls == ["a/s0", "b/s0", "a/s1", "b/s1"]  # the kept rows did not run again
    assert sorted(res.ran) == sorted(t["id"] for t in TASKS) and all(r["error"] == "" for r in res.rows)
    fresh = run_campaign(TASKS, tmp_path / "fresh", workers=1, progress=False).rows
    strip = lambda rows: sorted(({k: v for k, v in r.items() if k != "wall_seconds"} for r in rows), key=str)  # noqa: E731
    assert strip(read_results(tmp_path / "c")) == strip(fresh)


def test_a_costly_cell_or_a_failing_runner_is_extrapolated_and_keeps_nothing(monkeypatch):
    monkeypatch.setattr(estimate, "FULL_EPISODE_SECONDS", 0.0)
    est = estimate.calibrate(TASKS, run_task)
    assert est.rows == {} and est.full == 0 and est.seconds == pytest.approx(est.remaining) and est.seconds > 0
    monkeypatch.undo()

    def broken(task):
        raise RuntimeError("no")

    est = estimate.calibrate(TASKS, broken)
    assert est.rows == {} and est.full == 0 and est.seconds == pytest.approx(est.remaining) and est.seconds > 0


def test_describe_says_how_each_cell_was_calibrated():
    line = estimate.describe(20, 3.44, 1, 1, "campaign", full=1)
    assert (
        line == "campaign: 20 episodes on 1 worker, estimated 3.4 s (calibrated on the first episode of 1 cell, kept)"
    )
    line = estimate.describe(30, 125.0, 3, 2, "compare", done=2, full=2)
    assert line == (
        "compare: 30 episodes (2 more already done) on 2 workers, estimated 2.1 min (calibrated on the first episode "
        "of each of 2 cells, kept and on a short episode of 1 more cell; episodes that end when every robot arrives "
        "take less)"
    )


def test_the_bench_runs_the_default_campaign_of_the_command(tmp_path, monkeypatch):
    import mj_saferl.experiments.campaign as campaign

    seen = []
    monkeypatch.setattr(campaign, "run_campaign", lambda tasks, *a, **kw: seen.append(tasks) or 1 / 0)
    monkeypatch.setattr(estimate, "calibrate", lambda tasks, runner=None: estimate.Estimate(1.0, 1.0, 1))
    assert cli.main(["campaign", "--seeds", "3", "--no-progress", "--out", str(tmp_path / "c")]) == 1
    assert seen == [_bench().default_tasks(3)]


def test_the_default_campaigns_estimate_is_within_its_stated_factor_of_the_run(tmp_path):
    """`mj-saferl campaign` without options: 20 episodes of the paper's critic; the estimate as the command makes it
    (its first episode run in full and kept), against the wall time of all 20 episodes."""
    tasks = _bench().default_tasks(20)
    estimate.calibrate(tasks[:1])  # this process loads MuJoCo and the kernel first: not the campaign's time
    t0 = time.perf_counter()
    est = estimate.calibrate(tasks, run_task)
    run_campaign(tasks, tmp_path / "c", workers=1, progress=False, done_rows=est.rows)
    real = time.perf_counter() - t0
    assert len(est.rows) == 1 and est.cells == 1
    assert 1 / DEFAULT_CAMPAIGN_FACTOR <= est.seconds / real <= DEFAULT_CAMPAIGN_FACTOR, (est.seconds, real)


def test_the_process_loading_is_not_counted_once_per_task(monkeypatch):
    """The first episode of a process loads MuJoCo and the kernel (0.45 s idle); the estimate of round 5 added that
    startup to every task (20 x 0.45 s: 11.1 s for a campaign of 2.5 s of loops, sent to 2 workers)."""
    import types

    import mj_saferl.experiments.episode as episode

    calls = []

    def fake(cfg, progress=False, reuse=False):
        calls.append(cfg.duration)
        startup = 0.45 if len(calls) == 1 else 0.002
        wall = 0.01 * cfg.duration  # 10 ms of loop per simulated second
        return types.SimpleNamespace(
            summary={"wall_seconds": wall, "sim_seconds": cfg.duration, "startup_seconds": startup}
        )

    monkeypatch.setattr(episode, "run_episode", fake)
    tasks = [{"id": f"s{s}", "cell": "c", "robots": 10, "duration": 20.0, "seed": s} for s in range(20)]
    est = estimate.calibrate(tasks)
    assert calls == [0.5, 0.5, 2.0, 8.0]  # the loading run again, then 4x longer while the loop is under 50 ms
    assert est.seconds == pytest.approx(20 * (0.002 + 0.01 * 20.0))


def _noisy_first_run(monkeypatch, calls):
    """run_episode faked: a process's first run loads (0.45 s) and reads 5x the loop rate; later ones 10 ms per
    simulated second."""
    import types

    import mj_saferl.experiments.episode as episode

    def fake(cfg, progress=False, reuse=False):
        calls.append(cfg.duration)
        first = len(calls) == 1
        wall = (0.05 if first else 0.01) * cfg.duration
        summary = {"wall_seconds": wall, "sim_seconds": cfg.duration, "startup_seconds": 0.45 if first else 0.002}
        return types.SimpleNamespace(summary=summary)

    monkeypatch.setattr(episode, "run_episode", fake)
    return [{"id": f"s{s}", "cell": "c", "robots": 10, "duration": 100.0, "seed": s} for s in range(20)]


def test_a_noisy_first_run_is_measured_again_before_a_cell_is_extrapolated(monkeypatch):
    calls, ran = [], []
    tasks = _noisy_first_run(monkeypatch, calls)
    # 0.05 s per simulated second: 5 s an episode, over FULL_EPISODE_SECONDS; warm and 4x longer: 1 s, under it
    est = estimate.calibrate(tasks, lambda task: ran.append(task.id) or {"id": task.id, "error": ""})
    assert calls == [0.5, 0.5, 2.0, 8.0] and ran == ["s0"] and est.full == 1 and list(est.rows) == ["s0"]


def test_an_errored_first_episode_is_kept_but_does_not_calibrate_its_cell(monkeypatch):
    calls = []
    tasks = _noisy_first_run(monkeypatch, calls)
    est = estimate.calibrate(tasks, lambda task: {"id": task.id, "error": "SafetyViolation: ..."})
    assert list(est.rows) == ["s0"] and est.full == 0  # kept (the campaign records it), its time not used
    assert est.remaining == pytest.approx(19 * (0.002 + 0.01 * 100.0))
