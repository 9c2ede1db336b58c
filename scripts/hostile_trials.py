"""Issue 10's hostile-user trials, re-run: configs, CLI invocations, signals, a full disk, concurrency and
numerical stress. Prints, per kind: tried / clean / traceback / hung / wrong.

    python scripts/hostile_trials.py [--quick] [--out DIR]

clean     : success, or one line on stderr with a documented exit code other than 1 (internal error)
traceback : a traceback, an internal error (exit 1), or more than one stderr line
hung      : no answer within the time limit
wrong     : an answer that is false: a summary.json for an unfinished run, collision_free = true with a
            logged distance <= r, non-strict JSON, a partial / empty / unplayable artefact, a survivor
            process, a refused second writer that still wrote, a torn or duplicate results row, a summary
            minimum distance that the log contradicts
"""

from __future__ import annotations

import argparse
import io
import json
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}

from mj_saferl import cli  # noqa: E402
from mj_saferl.artefacts import mp4_problem, png_problem  # noqa: E402
from mj_saferl.config import FIELD_NAMES  # noqa: E402
from mj_saferl.experiments.episode import STATUSES  # noqa: E402

COUNTS: dict[str, dict[str, int]] = {}
EXAMPLES: dict[str, list[str]] = {}


def record(kind: str, verdict: str, note: str = "") -> None:
    c = COUNTS.setdefault(kind, {"tried": 0, "clean": 0, "traceback": 0, "hung": 0, "wrong": 0})
    c["tried"] += 1
    c[verdict] += 1
    if verdict != "clean" and len(EXAMPLES.setdefault(kind, [])) < 5:
        EXAMPLES[kind].append(f"{verdict}: {note[:300]}")


def _strict(path: Path):
    def bad(name):
        raise ValueError(name)

    return json.loads(path.read_text(), parse_constant=bad)


def check_tree(root: Path) -> str | None:
    """Why the files under root are wrong (None: fine)."""
    for p in root.rglob("*"):
        if ".partial-" in p.name:
            return f"partial file left: {p}"
        if p.is_file() and p.stat().st_size == 0 and p.name not in (".mj_saferl.lock",):
            return f"empty file: {p}"
        if p.suffix == ".png" and png_problem(p):
            return f"{p}: {png_problem(p)}"
        if p.suffix == ".mp4" and mp4_problem(p):
            return f"{p}: {mp4_problem(p)}"
        if p.name == "summary.json":
            try:
                s = _strict(p)
            except ValueError as exc:
                return f"{p}: not strict JSON ({exc})"
            if isinstance(s, dict) and "status" in s:
                if s["status"] not in STATUSES:
                    return f"{p}: status {s['status']!r}"
                if s["status"] == "completed" and not s.get("control_steps"):
                    return f"{p}: completed with 0 control steps"
                log = p.parent / "log.npz"
                if s.get("collision_free") is True and log.exists():
                    md = np.load(log)["min_distance"]
                    if np.any(md[np.isfinite(md)] <= s["safety_distance"]):
                        return f"{p}: collision_free with a logged distance <= r"
    return None


class _Alarm(Exception):
    pass


def _alarm(signum, frame):
    raise _Alarm()


def in_process(argv: list[str], limit: float = 120.0):
    """(code, stderr) of cli.main(argv) in this process, or (None, '') when it took longer than limit."""
    out, err = io.StringIO(), io.StringIO()
    old = signal.signal(signal.SIGALRM, _alarm)
    signal.setitimer(signal.ITIMER_REAL, limit)
    try:
        with redirect_stdout(out), redirect_stderr(err):
            try:
                code = cli.main(argv)
            except SystemExit as exc:
                code = exc.code
    except _Alarm:
        return None, err.getvalue()
    except BaseException as exc:  # noqa: BLE001 - an escaped exception is a traceback
        return 1, f"escaped {type(exc).__name__}: {exc}\nTraceback"
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
    return code, err.getvalue()


def verdict(code, err: str, tree: Path | None = None) -> tuple[str, str]:
    if code is None:
        return "hung", err
    lines = err.strip().splitlines()
    if code == 1 or "Traceback" in err or len(lines) > 1 or code not in cli.EXIT_CODES:
        return "traceback", f"code {code}: {err.strip()}"
    if tree is not None:
        why = check_tree(tree)
        if why:
            return "wrong", why
    return "clean", ""


# -- 1. configurations ---------------------------------------------------------------------------

HOSTILE = [
    "0",
    "-1",
    "1e308",
    "-1e308",
    "1e-308",
    "1e-9",
    "nan",
    "inf",
    "-inf",
    "true",
    "false",
    '""',
    '"x"',
    "[]",
    "[[true, false]]",
    "[1, 2]",
    "9223372036854775807",
    "-9223372036854775808",
    "3",
    "0.5",
    '"unicycle"',
    "{a = 1}",
    "[" * 40 + "]" * 40,
    "1e6",
    "10000000",
]


def trial_configs(n: int, runs: int, work: Path, rng: random.Random) -> None:
    for i in range(n):
        lines = [f"{rng.choice(FIELD_NAMES)} = {rng.choice(HOSTILE)}" for _ in range(rng.randint(1, 3))]
        keys = [ln.split(" = ")[0] for ln in lines]
        if len(set(keys)) != len(keys):
            lines = lines[:1]
        f = work / f"cfg{i}.toml"
        f.write_text("\n".join(lines) + "\n")
        code, err = in_process(["config", "--config", str(f)], 60)
        v, note = verdict(code, err)
        record("configs", v, f"{lines}: {note}")
    # binary / huge / deep files
    for name, data in [
        ("binary", bytes(range(256)) * 8),
        ("utf16", "robots = 3\n".encode("utf-16")),
        ("deep", b"starts = " + b"[" * 10000 + b"]" * 10000),
        ("empty", b""),
    ]:
        f = work / f"{name}.toml"
        f.write_bytes(data)
        code, err = in_process(["config", "--config", str(f)], 60)
        record("configs", *verdict(code, err))
    code, err = in_process(["config", "--config", "/dev/zero"], 60)
    record("configs", *verdict(code, err))
    # a sample actually run (short), in the same process
    for i in range(runs):
        lines = [
            f"{rng.choice(['alpha', 'F', 'vmax', 'close_start', 'start_box', 'goal_circle_radius', 'weight_init_std', 'control_period', 'timestep', 'guard', 'robots'])} = "
            f"{rng.choice(['0.5', '1e6', '1e300', '0.11', '0.3', '2.0', '4', 'true', '0.01', '0.05'])}"
        ]
        lines += ["duration = 0.3"]
        d = work / f"run{i}"
        d.mkdir()
        f = d / "c.toml"
        f.write_text("\n".join(lines) + "\n")
        out = d / "out"
        code, err = in_process(["run", "--config", str(f), "--no-progress", "--out", str(out)], 300)
        v, note = verdict(code, err, d)
        record("configs", v, f"{lines}: {note}")


# -- 2. command lines ------------------------------------------------------------------------------


def cli_cases(work: Path, run_dir: Path) -> list[list[str]]:
    w = str(work)
    bad_log = work / "badlog"
    bad_log.mkdir()
    for f in ("summary.json", "config.toml", "model.xml"):
        (bad_log / f).write_bytes((run_dir / f).read_bytes())
    (bad_log / "log.npz").write_bytes((run_dir / "log.npz").read_bytes()[:200])
    cases = [
        ["run", "--robots", "-1"],
        ["run", "--robots", "0"],
        ["run", "--robots", "x"],
        ["run", "--robots", "10000000"],
        ["run", "--seed", "-1"],
        ["run", "--duration", "0"],
        ["run", "--duration", "1e-9"],
        ["run", "--duration", "nan"],
        ["run", "--duration", "1e308"],
        ["run", "--duration", "1e6"],
        ["run", "--set", "dynamics=unicycle", "--duration", "0.1"],
        ["run", "--set", "preset=3"],
        ["run", "--set", "file=x"],
        ["run", "--set", "="],
        ["run", "--set", "x"],
        ["run", "--set", "starts=[[true, false]]"],
        ["run", "--set", "detection_radius=1e308"],
        ["run", "--set", "log_interval=1e308"],
        ["run", "--set", "start_box=1e308"],
        ["run", "--set", "method=nope"],
        ["run", "--set", "guard=true"],
        ["run", "--set", "guard_gamma=0"],
        ["run", "--dynamics", ""],
        ["run", "--config", "/dev/zero"],
        ["run", "--config", "/"],
        ["run", "--config", "/nonexistent"],
        ["run", "--out", "/", "--overwrite", "--duration", "0.1"],
        ["run", "--out", ".", "--overwrite", "--duration", "0.1"],
        ["run", "--out", "..", "--overwrite", "--duration", "0.1"],
        ["run", "--out", "/proc/x", "--duration", "0.1"],
        ["run", "--out", w + "/" + "x" * 300, "--duration", "0.1"],
        ["run", "--out", str(run_dir / "summary.json") + "/x"],
        ["run", "--video", "--duration", "0.1"],
        ["run", "--video", "--width", "321", "--out", w + "/v1"],
        ["run", "--video", "--fps", "1e9", "--out", w + "/v2"],
        ["run", "--video", "--video-seconds", "1e9", "--out", w + "/v3"],
        ["run", "--bogus"],
        ["run", "--continue-on-violation", "--duration", "0.1", "--no-figures", "--out", w + "/cv"],
        ["config", "--robots", "1000000", "--scenario", "dense-random"],
        ["config", "--preset", "nope"],
        ["config", "--set", "robots=9223372036854775807"],
        ["config", "--set", "seed=-1"],
        ["render", w + "/nonexistent"],
        ["render", str(bad_log)],
        ["render", str(run_dir), "--fps", "0"],
        ["render", str(run_dir), "--width", "99999"],
        ["render", str(run_dir), "--height", "7"],
        ["figures", str(bad_log)],
        ["figures", "/"],
        ["figures", str(run_dir / "log.npz")],
        ["campaign", "--seeds", "0", "--out", w + "/c1"],
        ["campaign", "--seeds", "-3", "--out", w + "/c2"],
        ["campaign", "--modes", "", "--out", w + "/c3"],
        ["campaign", "--dynamics", "", "--out", w + "/c4"],
        ["campaign", "--first-seed", "-1", "--out", w + "/c5"],
        ["campaign", "--set", "robots=5", "--out", w + "/c6"],
        ["campaign", "--modes", "nope", "--out", w + "/c7"],
        ["campaign", "--workers", "0", "--out", w + "/c8"],
        ["campaign", "--out", str(run_dir)],
        ["campaign", "--address", "x", "--out", w + "/c9"],
        ["compare", "--seed-start", "-5", "--out", w + "/d1"],
        ["compare", "--methods", "", "--out", w + "/d2"],
        ["compare", "--methods", "nope", "--out", w + "/d3"],
        ["compare", "--seeds", "0", "--out", w + "/d4"],
        ["compare", "--out", str(run_dir)],
        ["nope"],
        [],
        ["--debugx"],
        ["run", "--help"],
    ]
    return cases


def trial_cli(work: Path, run_dir: Path) -> None:
    for argv in cli_cases(work, run_dir):
        before = {p for p in work.rglob("*")}
        code, err = in_process(argv, 300)
        v, note = verdict(code, err, None)
        if v == "clean":  # what this invocation wrote
            why = next(
                (
                    f"{p}: " + w
                    for p in sorted(set(work.rglob("*")) - before)
                    if p.is_dir()
                    for w in [check_tree(p)]
                    if w
                ),
                None,
            )
            if why:
                v, note = "wrong", why
        record("cli", v, f"{argv}: {note}")


# -- 3. signals -----------------------------------------------------------------------------------


def _session(sid: int) -> list[int]:
    out = []
    for p in Path("/proc").iterdir():
        if p.name.isdigit():
            try:
                st = (p / "stat").read_text()
            except OSError:
                continue
            f = st[st.rindex(")") + 2 :].split()
            if f[0] != "Z" and int(f[3]) == sid:
                out.append(int(p.name))
    return out


def trial_signals(work: Path, moments=(0.5, 2.0, 4.0, 8.0)) -> None:
    for cmd in ("run", "campaign"):
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            for at in moments:
                d = Path(tempfile.mkdtemp(dir=work))
                out = d / "o"
                argv = (
                    ["run", "--duration", "60", "--no-progress", "--out", str(out)]
                    if cmd == "run"
                    else [
                        "campaign",
                        "--robots",
                        "3",
                        "--seeds",
                        "50",
                        "--duration",
                        "2",
                        "--workers",
                        "2",
                        "--no-progress",
                        "--out",
                        str(out),
                    ]
                )
                p = subprocess.Popen(
                    [sys.executable, "-m", "mj_saferl", *argv],
                    env=ENV,
                    stdout=subprocess.PIPE,
                    stderr=subprocess.PIPE,
                    text=True,
                    start_new_session=True,
                    preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
                )
                time.sleep(at)
                p.send_signal(sig)
                try:
                    _, err = p.communicate(timeout=90)
                except subprocess.TimeoutExpired:
                    os.killpg(p.pid, signal.SIGKILL)
                    p.communicate()
                    record("signals", "hung", f"{cmd} {sig.name} at {at}s")
                    continue
                end = time.time() + 20
                while time.time() < end and _session(p.pid):
                    time.sleep(0.2)
                left = _session(p.pid)
                for q in left:
                    os.kill(q, signal.SIGKILL)
                note = f"{cmd} {sig.name} at {at}s"
                if left:
                    record("signals", "wrong", f"{note}: {len(left)} survivors")
                    continue
                if sig == signal.SIGKILL:
                    why = check_tree(d)
                    if cmd == "run" and out.exists():
                        why = why or "a run directory after SIGKILL"
                    record("signals", "wrong" if why else "clean", f"{note}: {why}")
                    continue
                if p.returncode not in (130, 0, 2):
                    record("signals", "traceback", f"{note}: exit {p.returncode}: {err.strip()[-300:]}")
                    continue
                v, why = verdict(p.returncode, err, d)
                if (
                    v == "clean"
                    and cmd == "run"
                    and p.returncode == 130
                    and (out.exists() or list(d.glob(".*incomplete*")))
                ):
                    v, why = "wrong", "interrupted run left a directory"
                record("signals", v, f"{note}: {why}")


# -- 4. a full disk (a file-size limit: writes fail with EFBIG, as with ENOSPC) ------------------------


def _limit(nbytes):
    import resource

    def fn():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (nbytes, nbytes))

    return fn


def trial_disk(work: Path, run_dir: Path) -> None:
    for limit in (2_000, 20_000, 200_000, 2_000_000):
        for kind, argv in [
            (
                "run",
                [
                    "run",
                    "--robots",
                    "10",
                    "--duration",
                    "2",
                    "--no-progress",
                    "--video",
                    "--width",
                    "160",
                    "--height",
                    "120",
                ],
            ),
            ("render", ["render", str(run_dir), "--width", "160", "--height", "120", "--no-progress"]),
            ("figures", ["figures", str(run_dir)]),
            (
                "campaign",
                ["campaign", "--robots", "3", "--seeds", "3", "--duration", "0.2", "--workers", "1", "--no-progress"],
            ),
        ]:
            d = Path(tempfile.mkdtemp(dir=work))
            out = d / ("v.mp4" if kind == "render" else "o")
            argv = argv + ["--out", str(out)]
            try:
                r = subprocess.run(
                    [sys.executable, "-m", "mj_saferl", *argv],
                    env=ENV,
                    capture_output=True,
                    text=True,
                    preexec_fn=_limit(limit),
                    timeout=300,
                )
            except subprocess.TimeoutExpired:
                record("disk", "hung", f"{kind} limit {limit}")
                continue
            v, why = verdict(r.returncode, r.stderr, d)
            if v == "clean" and r.returncode == 0 and kind == "render" and not out.exists():
                v, why = "wrong", "exit 0 without the video"
            if v == "clean" and r.returncode not in (0, 5):
                v, why = "wrong", f"exit {r.returncode}: {r.stderr.strip()}"
            record("disk", v, f"{kind} limit {limit}: {why}")


# -- 5. concurrency ------------------------------------------------------------------------------


def trial_concurrency(work: Path, repeats: int = 3) -> None:
    from mj_saferl.experiments.campaign import read_results

    for i in range(repeats):
        out = work / f"conc{i}"
        argv = [
            "campaign",
            "--robots",
            "3",
            "--seeds",
            "40",
            "--duration",
            "0.3",
            "--workers",
            "1",
            "--no-progress",
            "--out",
            str(out),
        ]
        a = subprocess.Popen(
            [sys.executable, "-m", "mj_saferl", *argv],
            env=ENV,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        time.sleep(6 + i)
        b = subprocess.run(
            [sys.executable, "-m", "mj_saferl", *argv], env=ENV, capture_output=True, text=True, timeout=600
        )
        try:
            _, aerr = a.communicate(timeout=900)
        except subprocess.TimeoutExpired:
            a.kill()
            record("concurrency", "hung", "first campaign")
            continue
        va, why_a = verdict(a.returncode, aerr, out)
        vb, why_b = verdict(b.returncode, b.stderr, out)
        rows = read_results(out)
        lines = (out / "results.csv").read_text().splitlines()
        ok_rows = len(rows) == 40 and len(lines) == 41 and len({r["id"] for r in rows}) == 40
        if "hung" in (va, vb):
            record("concurrency", "hung", f"{why_a} {why_b}")
        elif "traceback" in (va, vb):
            record("concurrency", "traceback", f"{why_a} {why_b}")
        elif not ok_rows or (
            b.returncode == 0
            and a.returncode == 0
            and "another mj-saferl process" not in b.stderr
            and "already done" not in b.stdout
        ):
            record("concurrency", "wrong", f"rows {len(rows)}, lines {len(lines)}; second: {b.returncode} {b.stderr}")
        else:
            record("concurrency", "clean")


# -- 6. numerical stress -----------------------------------------------------------------------------


def trial_stress(work: Path, n: int, rng: random.Random) -> None:
    from mj_saferl.core.kernel import DENSE_MAX

    for i in range(n):
        over = {
            "robots": rng.choice([2, 5, 10, 30]),
            "seed": rng.randrange(1000),
            "close_start": rng.choice([None, 0.1001, 0.105, 0.15]),
            "alpha": rng.choice([0.001, 10.0, 1e4]),
            "vmax": rng.choice([None, 2.0, 10.0]),
            "scenario": rng.choice(["paper", "antipodal", "head-on", "crossing"]),
            "dynamics": rng.choice(["integrator", "unicycle"]),
            "duration": 1.0,
            "stop_on_violation": rng.random() < 0.5,
            "timestep": 0.002,
            "control_period": 0.002,
            "log_interval": 0.002,
        }
        if over["close_start"] is None or over["scenario"] != "paper":
            over.pop("close_start")
        argv = ["run", "--no-progress", "--no-figures", "--out", str(work / f"s{i}")]
        for k, v in over.items():
            if v is not None:
                argv += ["--set", f"{k}={json.dumps(v)}"]
        code, err = in_process(argv, 300)
        v, note = verdict(code, err, work / f"s{i}" if (work / f"s{i}").exists() else None)
        sdir = work / f"s{i}"
        if v == "clean" and (sdir / "summary.json").exists():
            s = _strict(sdir / "summary.json")
            P = np.load(sdir / "log.npz")["positions"]
            A = np.load(sdir / "log.npz")["active"]
            if over["robots"] <= DENSE_MAX and s["min_distance"] is not None and over["dynamics"] == "integrator":
                iu = np.triu_indices(P.shape[1], 1)
                d = np.linalg.norm(P[:, iu[0]] - P[:, iu[1]], axis=2)
                d[~(A[:, iu[0]] & A[:, iu[1]])] = np.inf
                if abs(float(d.min()) - s["min_distance"]) > 1e-9:
                    v, note = "wrong", f"{over}: log min {d.min()} vs summary {s['min_distance']}"
        record("stress", v, f"{over}: {note}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer trials of each kind")
    ap.add_argument("--out", type=Path, default=None, help="work directory (default: a temporary one)")
    ap.add_argument("--kinds", default="configs,cli,signals,disk,concurrency,stress")
    args = ap.parse_args()
    work = args.out or Path(tempfile.mkdtemp(prefix="hostile-"))
    work.mkdir(parents=True, exist_ok=True)
    rng = random.Random(10)
    import mj_saferl

    run_dir = work / "good-run"
    if not run_dir.exists():
        mj_saferl.run_episode(mj_saferl.resolve(robots=3, duration=1.0), out=run_dir)
    kinds = args.kinds.split(",")
    t0 = time.time()
    if "configs" in kinds:
        trial_configs(100 if args.quick else 417, 8 if args.quick else 30, work / "configs", rng) if (
            work / "configs"
        ).mkdir(exist_ok=True) is None else None
    if "cli" in kinds:
        (work / "cli").mkdir(exist_ok=True)
        trial_cli(work / "cli", run_dir)
    if "signals" in kinds:
        (work / "signals").mkdir(exist_ok=True)
        trial_signals(work / "signals", (1.0, 4.0) if args.quick else (0.5, 2.0, 4.0, 8.0))
    if "disk" in kinds:
        (work / "disk").mkdir(exist_ok=True)
        trial_disk(work / "disk", run_dir)
    if "concurrency" in kinds:
        (work / "conc").mkdir(exist_ok=True)
        trial_concurrency(work / "conc", 1 if args.quick else 3)
    if "stress" in kinds:
        (work / "stress").mkdir(exist_ok=True)
        trial_stress(work / "stress", 8 if args.quick else 32, rng)
    print(f"{'kind':<12} {'tried':>6} {'clean':>6} {'traceback':>10} {'hung':>5} {'wrong':>6}")
    total = {"tried": 0, "clean": 0, "traceback": 0, "hung": 0, "wrong": 0}
    for kind, c in COUNTS.items():
        print(f"{kind:<12} {c['tried']:>6} {c['clean']:>6} {c['traceback']:>10} {c['hung']:>5} {c['wrong']:>6}")
        for k in total:
            total[k] += c[k]
    print(
        f"{'all':<12} {total['tried']:>6} {total['clean']:>6} {total['traceback']:>10} {total['hung']:>5} "
        f"{total['wrong']:>6}   ({time.time() - t0:.0f} s; work directory {work})"
    )
    for kind, ex in EXAMPLES.items():
        for e in ex:
            print(f"  {kind}: {e}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
