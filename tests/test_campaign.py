import csv
import json

import pytest

from mj_saferl import cli
from mj_saferl.experiments.campaign import COLUMNS, Task, grid, read_results, run_campaign, run_task

TINY = {"dynamics": "integrator", "duration": 0.5, "alpha": 10.0, "stabiliser_margin": 0.25}


def tiny_tasks():
    return [
        {"id": "a/s0", "cell": "a", "robots": 3, "seed": 0, **TINY},
        {"id": "a/s1", "cell": "a", "robots": 3, "seed": 1, **TINY},
        {"id": "b/s0", "cell": "b", "robots": 4, "seed": 0, **TINY},
        {"id": "b/s1", "cell": "b", "robots": 4, "seed": 1, **TINY},
    ]


def strip_wall(rows):
    return sorted(({k: v for k, v in r.items() if k != "wall_seconds"} for r in rows), key=lambda r: r["id"])


def test_campaign_is_deterministic_and_writes_summaries(tmp_path):
    r1 = run_campaign(tiny_tasks(), tmp_path / "one", workers=2, progress=False)
    r2 = run_campaign(tiny_tasks(), tmp_path / "two", workers=1, progress=False)
    assert len(r1.rows) == 4 and sorted(r1.ran) == sorted(t["id"] for t in tiny_tasks())
    assert all(r["error"] == "" for r in r1.rows), [r["error"] for r in r1.rows]
    assert strip_wall(r1.rows) == strip_wall(r2.rows)
    assert {r["robots"] for r in r1.rows} == {3, 4}
    with (tmp_path / "one" / "results.csv").open() as fh:
        header = next(csv.reader(fh))
    assert header == list(COLUMNS)
    summary = json.loads((tmp_path / "one" / "summary.json").read_text())
    assert set(summary) == {"a", "b"} and summary["a"]["episodes"] == 2
    cell = json.loads((tmp_path / "one" / "cells" / "b" / "summary.json").read_text())
    assert cell["cell"] == "b" and cell["errors"] == 0 and cell["all_reached_fraction"] is not None


CALLS = []


def interrupting_runner(task):
    CALLS.append(task.id)
    if len(CALLS) == 3:
        raise KeyboardInterrupt
    return run_task(task)


def counting_runner(task):
    CALLS.append(task.id)
    return run_task(task)


def test_interrupted_campaign_resumes_with_the_rest(tmp_path):
    CALLS.clear()
    with pytest.raises(KeyboardInterrupt):
        run_campaign(tiny_tasks(), tmp_path, workers=1, progress=False, runner=interrupting_runner)
    assert [r["id"] for r in read_results(tmp_path)] == ["a/s0", "a/s1"]
    CALLS.clear()
    res = run_campaign(tiny_tasks(), tmp_path, workers=1, progress=False, runner=counting_runner)
    assert CALLS == ["b/s0", "b/s1"]
    assert res.skipped == ["a/s0", "a/s1"] and res.ran == ["b/s0", "b/s1"]
    assert [r["id"] for r in res.rows] == ["a/s0", "a/s1", "b/s0", "b/s1"]
    CALLS.clear()
    run_campaign(tiny_tasks(), tmp_path, workers=1, progress=False, runner=counting_runner)
    assert CALLS == []


def test_errors_are_recorded_per_task(tmp_path):
    tasks = [
        {"id": "bad", "cell": "x", "robots": 3, "alpha": -1.0, **{k: v for k, v in TINY.items() if k != "alpha"}},
        {"id": "typo", "cell": "x", "robts": 3},
    ]
    res = run_campaign(tasks, tmp_path, workers=1, progress=False)
    errs = {r["id"]: r["error"] for r in res.rows}
    assert errs["bad"].startswith("ConfigError: alpha")
    assert "did you mean 'robots'" in errs["typo"]
    assert res.summaries["x"]["errors"] == 2


def test_runner_exception_becomes_an_error_row(tmp_path):
    def boom(task):
        raise RuntimeError("kaput")

    res = run_campaign([Task("t1", "c", {})], tmp_path, workers=1, progress=False, runner=boom)
    assert res.rows[0]["error"] == "RuntimeError: kaput"


def test_torn_last_line_is_dropped_on_resume(tmp_path):
    CALLS.clear()
    run_campaign(tiny_tasks()[:1], tmp_path, workers=1, progress=False, runner=counting_runner)
    with (tmp_path / "results.csv").open("a") as fh:
        fh.write("a/s1,a,1,3,integ")  # a crash mid-write
    CALLS.clear()
    res = run_campaign(tiny_tasks()[:2], tmp_path, workers=1, progress=False, runner=counting_runner)
    assert CALLS == ["a/s1"] and [r["id"] for r in res.rows] == ["a/s0", "a/s1"]


def test_grid_and_duplicate_ids():
    g = grid({"n3": {"robots": 3}, "n4": {"robots": 4}}, seeds=range(2), **TINY)
    assert [t.id for t in g] == ["n3/s0", "n3/s1", "n4/s0", "n4/s1"]
    assert g[3].config["robots"] == 4 and g[3].config["seed"] == 1
    with pytest.raises(ValueError, match="twice"):
        run_campaign([g[0], g[0]], "/nonexistent-not-created", progress=False)


def test_safety_violation_row_keeps_the_partial_summary(monkeypatch):
    import types

    import mj_saferl
    from mj_saferl.safety.audit import SafetyViolation

    def fake_run_episode(cfg, out=None, progress=None, overwrite=False, reuse=False):
        exc = SafetyViolation(0.25, (0, 1), 0.05, "swept", cfg.safety_distance)
        exc.result = types.SimpleNamespace(
            summary={
                "collision_free": False,
                "min_distance": 0.3,
                "robot_contacts": 0,
                "reached": 0,
                "all_reached": False,
                "sim_seconds": 0.25,
                "violations": 1,
                "min_swept_distance": 0.05,
            }
        )
        raise exc

    monkeypatch.setattr(mj_saferl, "run_episode", fake_run_episode)
    row = run_task({"id": "v", "cell": "v", "robots": 3, **TINY})
    assert row["error"].startswith("SafetyViolation: safety violation at t = 0.25 s: robots 0 and 1")
    assert row["collision_free"] is False and row["violations"] == 1 and row["min_swept_distance"] == 0.05
    assert row["robots"] == 3 and row["sim_seconds"] == 0.25


def _descendants(pid: int) -> list[int]:
    """Every process below pid (children, their children, ...), from /proc."""
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        try:
            kids = [int(k) for k in open(f"/proc/{p}/task/{p}/children").read().split()]
        except FileNotFoundError:
            continue
        out += kids
        todo += kids
    return out


def _running(pids: list[int]) -> list[int]:
    """The pids that exist and are not zombies."""
    alive = []
    for k in pids:
        try:
            state = open(f"/proc/{k}/stat").read().rsplit(")", 1)[1].split()[0]
        except FileNotFoundError:
            continue
        if state != "Z":
            alive.append(k)
    return alive


def _campaign_process(out, start_method: str):
    """A campaign of 40 tiny episodes on 2 local workers in a child process; returns it once a row is written
    and every worker runs, with its descendants (the workers, and with forkserver the server)."""
    import subprocess
    import sys
    import time

    code = (
        "from mj_saferl.experiments.campaign import LocalBackend, Task, run_campaign\n"
        "ts = [Task(f's{s}', 'c', dict(robots=3, duration=3.0, seed=s)) for s in range(40)]\n"
        f"run_campaign(ts, {str(out)!r}, backend=LocalBackend(2, {start_method!r}), progress=False)\n"
    )
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 180
    f = out / "results.csv"
    while time.time() < deadline:
        if f.exists() and len(f.read_text().splitlines()) >= 2:
            break
        time.sleep(0.1)
    return p, _descendants(p.pid)


def _kill_all(p, pids) -> None:
    import os
    import signal

    for k in [p.pid, *pids]:
        try:
            os.kill(k, signal.SIGKILL)
        except ProcessLookupError:
            pass
    p.wait()


@pytest.mark.parametrize("start_method", ["forkserver", "spawn"])
def test_sigterm_stops_workers_and_keeps_rows(tmp_path, start_method):
    """A killed campaign (SIGTERM: kill, a batch scheduler) keeps its rows and leaves no worker running."""
    import signal
    import time

    out = tmp_path / "camp"
    p, procs = _campaign_process(out, start_method)
    try:
        assert len(procs) >= 2, "expected worker processes"
        p.send_signal(signal.SIGTERM)
        p.wait(timeout=60)
        time.sleep(1.0)
        assert _running(procs) == []
    finally:
        _kill_all(p, procs)
    rows = (out / "results.csv").read_text().splitlines()
    assert 2 <= len(rows) < 41


@pytest.mark.parametrize("start_method", ["forkserver", "spawn"])
def test_sigkilled_campaign_takes_its_workers_along(tmp_path, start_method):
    """SIGKILL gives the campaign no chance to end its workers: they (and the fork server) die with it
    (prctl(PR_SET_PDEATHSIG) chained campaign -> server -> worker), and stop writing rows."""
    import signal
    import time

    out = tmp_path / "camp"
    p, procs = _campaign_process(out, start_method)
    try:
        workers = [k for k in procs if _descendants(k) == []]
        assert len(workers) >= 2 and (start_method == "spawn" or len(procs) > len(workers)), procs
        p.send_signal(signal.SIGKILL)
        p.wait(timeout=60)
        deadline = time.time() + 10
        while _running(procs) and time.time() < deadline:
            time.sleep(0.1)
        assert _running(procs) == []
        n = len((out / "results.csv").read_text().splitlines())
        time.sleep(1.0)
        assert len((out / "results.csv").read_text().splitlines()) == n < 41
    finally:
        _kill_all(p, procs)


def forked_worker_probe(task):
    """A runner that reports how its worker process started (from the fork server? warmed there?)."""
    import os
    import sys

    server = sys.modules.get("mj_saferl.experiments.warm")
    row = run_task(task)
    row["error"] = (
        "no server"
        if server is None
        else f"parent is server: {os.getppid() == server.SERVER_PID}; warm: {server.WARM_ERROR or 'ok'}; "
        f"armed: {server.ARMED}"
    )
    return row


def test_forkserver_workers_start_warm_and_give_the_serial_rows(tmp_path):
    """The default local backend on Linux forks its workers from one server that has run the warm-up episodes
    (so a worker's first episode does not load the kernel); the rows equal an in-process campaign's."""
    from mj_saferl.experiments.campaign import START_METHOD, LocalBackend

    assert START_METHOD == "forkserver" and LocalBackend(2).start_method == "forkserver"
    probe = run_campaign(
        tiny_tasks()[:2], tmp_path / "p", backend=LocalBackend(1), progress=False, runner=forked_worker_probe
    )
    assert [r["error"] for r in probe.rows] == ["parent is server: True; warm: ok; armed: True"] * 2
    r1 = run_campaign(tiny_tasks(), tmp_path / "one", backend=LocalBackend(1), progress=False)
    r2 = run_campaign(tiny_tasks(), tmp_path / "two", workers=1, progress=False)
    assert strip_wall(r1.rows) == strip_wall(r2.rows)
    with pytest.raises(ValueError, match="start_method: got 'fork'"):
        LocalBackend(2, "fork")


def test_worker_init_refuses_a_process_not_forked_for_this_campaign():
    """_worker_init in a process that is not a worker of the given campaign exits at once (here: a fork
    whose parent is not that campaign, and a 'forkserver' worker without the server module)."""
    import os

    from mj_saferl.experiments.campaign import _worker_init

    for args in [(1, "spawn"), (os.getpid(), "forkserver")]:
        pid = os.fork()
        if pid == 0:  # the child: _worker_init must os._exit(1); reaching the next line is a failure
            try:
                _worker_init(*args)
            finally:
                os._exit(0)
        _, status = os.waitpid(pid, 0)
        assert os.waitstatus_to_exitcode(status) == 1, args


def test_choose_workers_runs_small_campaigns_in_process():
    from mj_saferl.experiments.estimate import choose_workers

    assert choose_workers(5.9, 2, startup=3.0) == 1  # 5.9 s alone vs >= 3 + 2.95 s on two processes
    assert choose_workers(6.1, 2, startup=3.0) == 2
    assert choose_workers(3.9, 4, startup=3.0) == 1 and choose_workers(4.1, 4, startup=3.0) == 4
    assert choose_workers(1e6, 1) == 1


def test_free_cores_and_the_worker_plan_follow_the_load():
    from mj_saferl.experiments.estimate import free_cores, plan_workers

    assert free_cores(2, 0.1) == (2, 2, 0.1) and free_cores(2, 0.6) == (2, 1, 0.6)
    assert free_cores(2, 7.0)[1] == 1 and free_cores(8, 2.4)[1] == 6 and free_cores(1, 0.0)[1] == 1
    assert plan_workers(60.0, "campaign", cores=2, load=0.2) == (2, None)
    workers, note = plan_workers(60.0, "campaign", cores=8, load=5.0)
    assert workers == 3 and note == (
        "campaign: running the episodes on 3 worker processes: the load average 5.0 leaves 3 of this machine's 8 "
        "cores free (--workers N to use N)"
    )
    workers, note = plan_workers(2.0, "compare", cores=2, load=3.0)  # too little work for two processes anyway
    assert workers == 1 and note.startswith("compare: running the episodes in this process: their estimated 2.0 s")


def test_resumed_campaign_estimates_only_the_episodes_left(tmp_path, capsys, monkeypatch):
    import mj_saferl.experiments.estimate as estimate
    from mj_saferl.experiments.campaign import pending_tasks

    calibrated = []

    def fake(tasks, runner=None):
        calibrated.append([t.id for t in tasks])
        return estimate.Estimate(0.5 * len(tasks), 0.5 * len(tasks), 1)

    monkeypatch.setattr(estimate, "calibrate", fake)
    out = tmp_path / "c"
    argv = ["campaign", "--robots", "2", "--duration", "0.2", "--no-progress", "--workers", "1", "--out", str(out)]
    assert cli.main([*argv, "--seeds", "2"]) == 0
    assert capsys.readouterr().out.startswith("campaign: 2 episodes on 1 worker, estimated 1.0 s")
    assert cli.main([*argv, "--seeds", "3"]) == 0
    line = capsys.readouterr().out.splitlines()[0]
    assert line.startswith("campaign: 1 episodes (2 more already done) on 1 worker, estimated 0.5 s"), line
    assert calibrated[-1] == ["integrator-N2-paper/s2"]
    assert cli.main([*argv, "--seeds", "3"]) == 0
    assert capsys.readouterr().out.startswith("campaign: all 3 episodes are already done in ")
    assert len(calibrated) == 2  # nothing left: no calibration episode
    tasks = grid({"integrator-N2-paper": {"robots": 2}}, range(4))
    assert [t.id for t in pending_tasks(tasks, out)] == ["integrator-N2-paper/s3"]
    assert len(pending_tasks(tasks, tmp_path / "new")) == 4 and len(pending_tasks(tasks, None)) == 4


def test_paper_unicycle_seed_45_is_an_error_row_and_exit_code_7(tmp_path, capsys):
    """The README's default campaign: the unbounded paper mode (no vmax) flings unicycle 1 of seed 45 away
    when a pair nears r (|u| ~ 1e6 m/s at 0.126 m, t = 0.538 s) and MuJoCo diverges: recorded, not hidden."""
    argv = ["campaign", "--dynamics", "unicycle", "--robots", "10", "--modes", "paper", "--first-seed", "45"]
    code = cli.main([*argv, "--seeds", "1", "--workers", "1", "--no-progress", "--out", str(tmp_path / "c")])
    assert code == cli.EXIT_EPISODE_ERRORS == 7
    (row,) = read_results(tmp_path / "c")
    assert row["id"] == "unicycle-N10-paper/s45" and row["collision_free"] is None
    assert row["error"].startswith("NonFiniteError: MuJoCo reported an unstable simulation (BADCTRL) by t = 0.556 s")
    assert "1 of 1 episodes ended in an error" in capsys.readouterr().err


def test_campaign_without_workers_says_when_it_runs_in_process(tmp_path, capsys, monkeypatch):
    import mj_saferl.experiments.campaign as campaign
    import mj_saferl.experiments.estimate as estimate

    seen = []
    real = campaign.run_campaign

    def spy(*a, **kw):
        seen.append(kw["workers"])
        return real(*a, **kw)

    monkeypatch.setattr(campaign, "run_campaign", spy)
    monkeypatch.setattr("os.cpu_count", lambda: 2)
    monkeypatch.setattr("os.sched_getaffinity", lambda pid: {0, 1}, raising=False)
    argv = ["campaign", "--robots", "2", "--seeds", "1", "--duration", "0.2", "--no-progress"]
    for work, load, workers in [(0.5, 0.1, 1), (60.0, 0.1, 2), (60.0, 4.5, 1)]:
        monkeypatch.setattr("os.getloadavg", lambda load=load: (load, load, load))
        monkeypatch.setattr(
            estimate, "calibrate", lambda tasks, runner=None, work=work: estimate.Estimate(work, work, 1)
        )
        assert cli.main([*argv, "--out", str(tmp_path / f"c{work}-{load}")]) == 0
        out = capsys.readouterr().out.splitlines()
        assert seen[-1] == workers
        if work < 1:
            assert out[0].startswith("campaign: running the episodes in this process: their estimated 0.5 s")
            assert out[1].startswith("campaign: 1 episodes on 1 worker, estimated 0.5 s")
        elif workers == 1:  # enough work for two processes, but the machine's other jobs hold its cores
            assert out[0] == (
                "campaign: running the episodes in this process: the load average 4.5 leaves 1 of this "
                "machine's 2 cores free (--workers N to use N)"
            )
            assert out[1].startswith("campaign: 1 episodes on 1 worker, estimated 60 s")
        else:
            assert out[0].startswith("campaign: 1 episodes on 2 workers, estimated 30 s")
    assert cli.main([*argv, "--workers", "2", "--no-estimate", "--out", str(tmp_path / "c3")]) == 0
    assert seen[-1] == 2


# -- Ray backend ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def ray_instance():
    """One local Ray instance (2 CPUs) for the module's Ray tests; RayBackend leaves it running."""
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, logging_level="ERROR")
    yield ray
    ray.shutdown()


def test_ray_backend_gives_the_rows_of_the_local_backend(tmp_path, ray_instance):
    from mj_saferl.experiments.campaign import RayBackend, get_backend

    be = get_backend("ray")
    assert isinstance(be, RayBackend) and be.workers == 2
    r_ray = run_campaign(tiny_tasks(), tmp_path / "ray", backend=be, progress=False)
    r_local = run_campaign(tiny_tasks(), tmp_path / "local", backend="local", workers=2, progress=False)
    assert all(r["error"] == "" for r in r_ray.rows), [r["error"] for r in r_ray.rows]
    assert strip_wall(r_ray.rows) == strip_wall(r_local.rows)
    assert ray_instance.is_initialized()  # not shut down: the backend did not start it
    again = run_campaign(tiny_tasks(), tmp_path / "ray", backend="ray", progress=False)
    assert again.ran == [] and len(again.skipped) == 4


def test_ray_backend_stops_early_consumers_cleanly(ray_instance):
    from mj_saferl.experiments.campaign import RayBackend

    it = RayBackend().map(run_task, [Task(f"s{s}", "c", dict(robots=3, seed=s, **TINY)) for s in range(4)])
    first = next(it)
    it.close()  # like an interrupt: the rest is cancelled
    assert first["error"] == "" and first["id"].startswith("s")


def test_missing_ray_is_a_one_line_error(monkeypatch, tmp_path, capsys):
    import sys

    from mj_saferl import cli
    from mj_saferl.experiments.campaign import RayBackend

    monkeypatch.setitem(sys.modules, "ray", None)  # "import ray" fails
    with pytest.raises(ImportError, match=r"pip install 'mj-saferl\[ray\]'"):
        RayBackend()
    assert cli.main(["campaign", "--backend", "ray", "--out", str(tmp_path / "c"), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "pip install 'mj-saferl[ray]'" in err


def test_campaign_and_compare_exit_nonzero_and_count_errored_episodes(tmp_path, capsys):
    # a start pair 0.1001 m apart (r = 0.1): the repulsion of (10) commands ~1e13 m/s, MuJoCo goes unstable
    bad = ["--set", "close_start=0.1001", "--duration", "0.05", "--no-progress", "--workers", "1"]
    code = cli.main(["campaign", "--robots", "2", "--seeds", "2", "--out", str(tmp_path / "c"), *bad])
    assert code == cli.EXIT_EPISODE_ERRORS
    assert (tmp_path / "c" / "summary.json").exists() and len(read_results(tmp_path / "c")) == 2
    assert "2 of 2 episodes ended in an error" in capsys.readouterr().err
    code = cli.main(
        [
            "compare",
            "--methods",
            "critic",
            "--robots",
            "2",
            "--seeds",
            "1",
            "--out",
            str(tmp_path / "m"),
            "--set",
            "close_start=0.1001",
            "--set",
            "duration=0.05",
            "--set",
            "vmax=1e15",
            "--no-progress",
            "--workers",
            "1",
        ]
    )
    assert code == cli.EXIT_EPISODE_ERRORS
    assert "1 of 1 episodes ended in an error" in capsys.readouterr().err
    ok = cli.main(
        [
            "campaign",
            "--robots",
            "2",
            "--seeds",
            "1",
            "--duration",
            "0.05",
            "--no-progress",
            "--workers",
            "1",
            "--out",
            str(tmp_path / "ok"),
        ]
    )
    assert ok == 0


def test_estimate_calibrates_guarded_and_unguarded_cells_apart(monkeypatch):
    """The campaign modes paper / guard differ only in guard and vmax: each is its own calibration cell."""
    import types

    import mj_saferl.experiments.episode as episode
    from mj_saferl.experiments.estimate import estimate_seconds

    seen = []

    def fake(cfg, progress=False, reuse=False):
        seen.append((cfg.guard, cfg.vmax))
        wall = 0.4 if cfg.guard else 0.1  # per 0.5 s simulated
        return types.SimpleNamespace(summary={"wall_seconds": wall, "sim_seconds": 0.5, "startup_seconds": 0.0})

    monkeypatch.setattr(episode, "run_episode", fake)
    from mj_saferl.experiments.campaign import mode_overrides

    tasks = [
        {"id": f"{m}/s{s}", "cell": m, "robots": 2, "duration": 1.0, "seed": s, **mode_overrides(m, "integrator")}
        for m in ("paper", "guard")
        for s in range(2)
    ]
    seconds, cells = estimate_seconds(tasks)
    assert cells == 2 and sorted(seen) == [(False, None), (True, 2.0)]
    assert seconds == pytest.approx(2 * 0.2 + 2 * 0.8)
