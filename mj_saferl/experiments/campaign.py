"""Campaigns: many episodes (cells x seeds), run in parallel, one CSV row each, resumable.

A task is ``{"id": ..., "cell": ..., <Config fields>}`` (or a :class:`Task`). ``run_campaign`` runs
the tasks whose id is not yet in ``out_dir/results.csv``, appends one row per finished task (flushed
at once, so an interrupted campaign keeps what it finished), then writes ``out_dir/summary.json``
(every cell) and ``out_dir/cells/<cell>/summary.json``.

Execution is behind a tiny backend interface, ``backend.map(fn, tasks)`` yielding ``fn(task)``
results in completion order; :class:`LocalBackend` (processes on this machine, spawn-safe),
:class:`SerialBackend` (in-process) and :class:`RayBackend` (a local or remote Ray cluster) ship here.

The results table's columns are :data:`COLUMNS` unless a ``columns`` dict (name -> type) is given, e.g.
:mod:`mj_saferl.compare` adds the method, the scenario and the metrics of :mod:`mj_saferl.metrics`.
"""

from __future__ import annotations

import csv
import errno
import io
import json
import math
import os
import re
import signal
import sys
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator

from ..artefacts import write_text
from ..config import PAPER_CONTROLLER, ConfigError
from .outdir import pid_alive

RESULTS = "results.csv"
LOCK = ".mj_saferl.lock"  # held (flock, exclusive) by the one process writing a campaign / comparison directory

# row columns, in CSV order, with their types (for reading back)
COLUMNS: dict[str, type] = {
    "id": str,
    "cell": str,
    "seed": int,
    "robots": int,
    "dynamics": str,
    "collision_free": bool,
    "min_distance": float,
    "robot_contacts": int,
    "reached": int,
    "all_reached": bool,
    "violations": int,
    "min_swept_distance": float,
    "mujoco_warnings": int,
    "guard_modified": int,
    "sim_seconds": float,
    "wall_seconds": float,
    "error": str,
}
_TASK_KEYS = ("id", "cell")


@dataclass(frozen=True)
class Task:
    """One episode of a campaign: a unique id, a cell label (what is averaged over) and Config overrides."""

    id: str
    cell: str = ""
    config: dict = field(default_factory=dict)

    @classmethod
    def from_any(cls, t) -> "Task":
        """A Task from a Task, or a dict ``{"id", "cell", "config": {...}}`` or ``{"id", "cell", **fields}``."""
        if isinstance(t, Task):
            return t
        if not isinstance(t, dict):
            raise TypeError(f"task: got {type(t).__name__}, expected a Task or a dict with an 'id'")
        if "id" not in t:
            raise ValueError(f"task: got keys {sorted(t)}, expected an 'id'")
        cfg = dict(t.get("config") or t.get("overrides") or {})
        cfg.update({k: v for k, v in t.items() if k not in _TASK_KEYS + ("config", "overrides")})
        return cls(str(t["id"]), str(t.get("cell", "")), cfg)


# -- one task ---------------------------------------------------------------------------------


def _num(v):
    return "" if v is None else v


def run_task(task, metrics: Callable | None = None) -> dict:
    """Resolve the task's Config, run the episode (no run directory) and flatten its summary to a row.

    Exceptions (a bad config, a SafetyViolation, a non-finite state...) are caught and recorded in
    the row's ``error`` column as ``"<Type>: <message>"``. metrics: ``fn(EpisodeResult) -> dict`` of
    extra columns (also applied to the partial result a SafetyViolation carries).
    """
    import mj_saferl

    task = Task.from_any(task)
    row: dict[str, Any] = {k: "" for k in COLUMNS}
    row.update(id=task.id, cell=task.cell)
    row.update({k: task.config[k] for k in ("seed", "robots", "dynamics") if k in task.config})
    t0 = time.perf_counter()
    try:
        cfg = mj_saferl.resolve(**task.config)
        row.update(seed=cfg.seed, robots=cfg.robots, dynamics=cfg.dynamics)
        result = mj_saferl.run_episode(cfg, out=None, progress=False, reuse=True)  # one episode at a time here
        _flatten(row, result.summary)
        if metrics is not None:
            row.update(metrics(result))
    except Exception as exc:  # noqa: BLE001 - recorded per task, the campaign goes on
        row["error"] = _error_text(exc)
        partial = getattr(exc, "result", None)  # e.g. SafetyViolation.result
        if isinstance(getattr(partial, "summary", None), dict):
            try:
                _flatten(row, partial.summary)
                if metrics is not None:
                    row.update(metrics(partial))
            except (KeyError, TypeError, ValueError):
                pass
    row["wall_seconds"] = time.perf_counter() - t0
    return row


def _flatten(row: dict, s: dict) -> None:
    row.update(
        collision_free=_num(s["collision_free"]),
        min_distance=_num(s["min_distance"]),
        robot_contacts=int(s["robot_contacts"]),
        reached=int(s["reached"]),
        all_reached=bool(s["all_reached"]),
        sim_seconds=float(s["sim_seconds"]),
        violations=_num(s.get("violations")),
        min_swept_distance=_num(s.get("min_swept_distance")),
        mujoco_warnings=sum(s.get("mujoco_warnings", {}).values()),
        guard_modified=_num((s.get("guard") or {}).get("modified")),
    )


def _error_text(exc: BaseException) -> str:
    msg = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {msg}" if msg else type(exc).__name__


class _Guarded:
    """Wraps a runner so that an exception it raises becomes an error row (KeyboardInterrupt passes)."""

    def __init__(self, fn: Callable[[Task], dict], columns: dict = COLUMNS):
        self.fn, self.columns = fn, columns

    def __call__(self, task: Task) -> dict:
        t0 = time.perf_counter()
        try:
            row = self.fn(task)
        except Exception as exc:  # noqa: BLE001
            row = {"error": _error_text(exc), "wall_seconds": time.perf_counter() - t0}
        return _table_row(task, row, self.columns)


def _table_row(task: Task, row: dict, columns: dict) -> dict:
    """A runner's row as results.csv holds it: every column (missing ones empty), nothing else, the task's id."""
    out = {k: "" for k in columns}
    out.update(id=task.id, cell=task.cell)
    out.update({k: v for k, v in row.items() if k in columns})
    out["id"], out["cell"] = task.id, task.cell
    return out


# -- backends ---------------------------------------------------------------------------------


class SerialBackend:
    """Runs tasks one after the other in this process (debugging, tests, a single core)."""

    def map(self, fn: Callable, tasks: Iterable) -> Iterator:
        for t in tasks:
            yield fn(t)

    def close(self) -> None:
        pass


PR_SET_PDEATHSIG = 1  # linux/prctl.h
# how LocalBackend starts its workers: forked from a server that has loaded the kernel (Linux, where the
# die-with-the-parent chain is armed with prctl), else spawned (each worker imports and loads the kernel itself)
START_METHOD = "forkserver" if sys.platform.startswith("linux") else "spawn"
PRELOAD = "mj_saferl.experiments.warm"  # what the fork server imports once (see that module)


def arm_parent_death() -> bool:
    """prctl(PR_SET_PDEATHSIG, SIGKILL) for this process (Linux); False where unavailable."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def _worker_init(parent: int, start_method: str = "spawn") -> None:
    """In each worker process: die with the campaign process ``parent`` (a SIGKILLed campaign leaves no workers
    running queued episodes). Ctrl-C is the parent's to handle (it ends the workers), so the workers ignore
    SIGINT.

    spawn: the worker's parent is the campaign; Linux prctl(PR_SET_PDEATHSIG, SIGKILL), elsewhere a thread that
    watches the parent's pid. forkserver: the worker's parent is the fork server (:mod:`warm`), which armed
    the same signal against the campaign when it started; the worker arms it against the server, so the
    campaign's death kills the server and the server's the worker. Where the server could not arm it, the
    thread watches the campaign's pid instead."""
    import threading

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    armed = arm_parent_death()
    direct, watch_pid = parent, None  # the process whose death the signal follows; a pid the thread watches
    if start_method == "forkserver":
        server = sys.modules.get(PRELOAD)
        if server is None or server.CAMPAIGN_PID != parent:  # not forked from a server of this campaign
            os._exit(1)
        direct = server.SERVER_PID
        if not server.ARMED:
            watch_pid = parent
    if os.getppid() != direct:  # the parent died before the signal was armed
        os._exit(1)
    if not armed:
        watch_pid = direct if watch_pid is None else watch_pid

    if watch_pid is not None:

        def watch():
            while True:
                if os.getppid() != direct or not pid_alive(watch_pid):
                    os._exit(1)
                time.sleep(1.0)

        threading.Thread(target=watch, name="mj_saferl-parent-watch", daemon=True).start()


def _forkserver_context():
    """multiprocessing's forkserver context with the server started now (from this thread) preloading
    :data:`PRELOAD` (and the main module, as spawn would import it); None if it cannot be started."""
    import multiprocessing
    from multiprocessing import forkserver

    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(["__main__", PRELOAD])
    try:
        forkserver.ensure_running()
    except OSError:
        return None
    return ctx


class LocalBackend:
    """Processes on this machine (``ProcessPoolExecutor``; no forked MuJoCo state).

    workers: processes (default: all cores). start_method: "forkserver" (default on Linux: workers forked from
    one server process that imported the package and loaded the compiled kernel once, :mod:`warm`; a server
    lives as long as this process and is reused by later campaigns) or "spawn" (each worker a fresh
    interpreter: the default elsewhere). Either way a worker gets this process's sys.path and working directory
    at submission and imports ``fn``'s module itself (a registration made at runtime here is unknown there);
    a forked worker's environment variables are the server's, i.e. this process's when the server started.
    ``map`` yields results in completion order and keeps at most 2 x workers tasks in flight; on an exception
    or KeyboardInterrupt it cancels the rest. fn must be importable (a module-level function or a picklable
    object).
    """

    def __init__(self, workers: int | None = None, start_method: str | None = None):
        self.workers = max(1, int(workers or os.cpu_count() or 1))
        method = START_METHOD if start_method is None else start_method
        if method not in ("forkserver", "spawn"):
            raise ValueError(f"start_method: got {method!r}, expected 'forkserver' or 'spawn'")
        self.start_method = method

    def map(self, fn: Callable, tasks: Iterable) -> Iterator:
        import multiprocessing

        ctx = _forkserver_context() if self.start_method == "forkserver" else None
        method = "spawn" if ctx is None else "forkserver"
        ex = ProcessPoolExecutor(
            self.workers,
            mp_context=ctx or multiprocessing.get_context("spawn"),
            initializer=_worker_init,
            initargs=(os.getpid(), method),
        )
        it = iter(tasks)
        pending = set()
        try:
            for t in it:
                pending.add(ex.submit(fn, t))
                if len(pending) >= 2 * self.workers:
                    break
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for f in done:
                    yield f.result()
                for t in it:
                    pending.add(ex.submit(fn, t))
                    if len(pending) >= 2 * self.workers:
                        break
        except BaseException:
            # interrupted (Ctrl-C, or SIGTERM turned into KeyboardInterrupt by run_campaign): the workers
            # must not go on with queued episodes nobody will record
            for proc in list(getattr(ex, "_processes", {}).values()):
                proc.terminate()
            raise
        finally:
            for f in pending:
                f.cancel()
            ex.shutdown(wait=True, cancel_futures=True)

    def close(self) -> None:
        pass


_END = object()


def _call(fn, task):
    return fn(task)


class RayBackend:
    """Ray tasks, on a running cluster (``address``, e.g. "auto" or "ray://head:10001") or on a local
    instance started here with ``workers`` CPUs (default: all). One CPU per task; ``map`` yields results
    in completion order (``ray.wait``), keeps at most 2 x cluster CPUs in flight and cancels the rest on
    an exception or KeyboardInterrupt (SIGTERM under run_campaign). ``close`` shuts down an instance
    this backend started (one that was already initialised is left running). On a remote cluster every
    node needs the same mj_saferl installed (the runner is pickled by reference).
    """

    def __init__(self, address: str | None = None, workers: int | None = None):
        try:
            import ray
        except ImportError:
            raise ImportError(RAY_MISSING) from None
        self.ray = ray
        self.owned = not ray.is_initialized()
        if self.owned:
            check_ray_address(address)  # an unreachable cluster: one line now, not minutes of retries
            ray.init(
                address=address,
                num_cpus=None if address else workers,
                include_dashboard=False,
                log_to_driver=False,
                logging_level="ERROR",
            )
        self.workers = max(1, int(workers or ray.cluster_resources().get("CPU", 1)))

    def map(self, fn: Callable, tasks: Iterable) -> Iterator:
        ray = self.ray
        remote = ray.remote(num_cpus=1, max_retries=0)(_call)
        fn_ref = ray.put(fn)
        it = iter(tasks)
        pending: list = []

        def fill():
            while len(pending) < 2 * self.workers:
                t = next(it, _END)
                if t is _END:
                    return
                pending.append(remote.remote(fn_ref, t))

        try:
            fill()
            while pending:
                done, rest = ray.wait(pending, num_returns=1)
                pending[:] = rest
                for ref in done:
                    yield ray.get(ref)
                fill()
        finally:
            for ref in pending:  # interrupted: nobody will record these
                ray.cancel(ref, force=True)

    def close(self) -> None:
        if self.owned and self.ray.is_initialized():
            self.ray.shutdown()
        self.owned = False


RAY_CONNECT_TIMEOUT = 3.0  # s: how long check_ray_address waits for the cluster's port to answer


def check_ray_address(address: str | None, timeout: float = RAY_CONNECT_TIMEOUT) -> None:
    """A Ray address "host:port" or "ray://host:port" must accept a TCP connection within ``timeout``
    (ray.init would otherwise retry for minutes); ConfigError in one line if not. None and "auto" (Ray finds
    its own cluster) pass unchecked."""
    import socket

    if address is None or address in ("auto", "local"):
        return
    hostport = address.removeprefix("ray://")
    host, sep, port = hostport.rpartition(":")
    host = host.strip("[]")  # [::1]:6379
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ConfigError(
            f"--address: got {address!r}, expected host:port or ray://host:port of a running Ray cluster, or auto"
        )
    try:
        with socket.create_connection((host, int(port)), timeout=timeout):
            pass
    except OSError as exc:
        if isinstance(exc, TimeoutError):
            why = f"no answer in {timeout:g} s"
        else:
            why = exc.strerror or type(exc).__name__
        raise ConfigError(
            f"--address: cannot reach a Ray cluster at {address!r} ({why}), expected a running one "
            "(ray start --head), or no --address for a local instance"
        ) from None


BACKENDS = ("local", "serial", "ray")
RAY_MISSING = "backend 'ray': ray is not installed; pip install 'mj-saferl[ray]'"


def get_backend(backend=None, workers: int | None = None, address: str | None = None):
    """A backend object from None (local processes, or serial for workers=1), "local", "serial", "ray"
    (``address``: a running cluster, else a local instance) or itself."""
    if backend is None:
        return SerialBackend() if workers == 1 else LocalBackend(workers)
    if backend == "local":
        return LocalBackend(workers)
    if backend == "serial":
        return SerialBackend()
    if backend == "ray":
        return RayBackend(address, workers)
    if hasattr(backend, "map"):
        return backend
    raise ValueError(f"backend: got {backend!r}, expected one of {list(BACKENDS)} or an object with map(fn, tasks)")


# -- one writer per directory ------------------------------------------------------------------


class DirectoryLocked(RuntimeError):
    """Another process is writing this campaign / comparison directory."""


_HELD: dict[str, list] = {}  # realpath -> [fd, depth]: this process's locks (re-entrant: compare -> campaign)


@contextmanager
def lock_dir(out_dir: str | Path):
    """Hold an exclusive lock on ``out_dir`` (created if missing) for the block: ``flock`` on
    ``out_dir/.mj_saferl.lock``.
    A second writer (another process) is refused at once with :class:`DirectoryLocked` naming the holder's pid.
    The lock goes with the process (a killed campaign frees it)."""
    out_dir = Path(out_dir)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"--out: cannot create {out_dir}: {exc.strerror or exc}") from None
    key = os.path.realpath(out_dir)
    if key in _HELD:
        _HELD[key][1] += 1
        try:
            yield
        finally:
            _HELD[key][1] -= 1
        return
    path = out_dir / LOCK
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | getattr(os, "O_CLOEXEC", 0), 0o644)
    except OSError as exc:
        raise ConfigError(f"--out: cannot create the lock file {path}: {exc.strerror or exc}") from None
    try:
        _flock(fd)
    except BlockingIOError:
        try:
            holder = os.pread(fd, 32, 0).decode("ascii", "replace").strip() or "?"
        except OSError:
            holder = "?"
        os.close(fd)
        raise DirectoryLocked(
            f"--out: {out_dir} is being written by another mj-saferl process (pid {holder}); "
            "expected one writer per directory (wait for it, or use another --out)"
        ) from None
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        _HELD[key] = [fd, 1]
        yield
    finally:
        _HELD.pop(key, None)
        os.close(fd)  # releases the lock


def _flock(fd: int) -> None:
    try:
        import fcntl
    except ImportError:  # not POSIX: a lock byte via msvcrt
        import msvcrt

        try:
            msvcrt.locking(fd, msvcrt.LK_NBLCK, 1)
        except OSError:
            raise BlockingIOError from None
        return
    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)


# -- results file -----------------------------------------------------------------------------


def _fmt(v) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    return str(v)


def _parse(col: str, s: str, columns: dict = COLUMNS):
    t = columns[col]
    if s == "":
        return "" if t is str else None
    if t is bool:
        return s == "true"
    if t is int:
        return int(s)
    if t is float:
        return float(s)
    return s


def _read_results(path: Path, columns: dict) -> list[dict]:
    if not path.exists():
        return []
    rows: dict[str, dict] = {}
    with path.open(newline="", encoding="utf-8") as fh:
        reader = csv.reader(fh)
        header = next(reader, None)
        if header is None:
            return []
        if header != list(columns):
            raise ConfigError(
                f"{path}: header {header[:4]}... differs from the expected columns "
                f"{list(columns)[:4]}...; expected a results table this command wrote (or a new --out)"
            )
        for rec in reader:
            if len(rec) != len(header):
                continue
            try:
                row = {c: _parse(c, v, columns) for c, v in zip(header, rec)}
            except ValueError:
                continue
            rows[row["id"]] = row
    return list(rows.values())


def _todo(tasks: list[Task], errors: dict[str, str], retry_errors: bool) -> list[Task]:
    """The tasks without a recorded row (``errors``: id -> its row's error text), and with ``retry_errors``
    those whose row has an error."""
    return [t for t in tasks if t.id not in errors or (retry_errors and errors[t.id])]


def pending_tasks(tasks, out_dir: str | Path | None, retry_errors: bool = False) -> list[Task]:
    """The tasks that :func:`run_campaign` into ``out_dir`` would run now: all of them for a new directory, else
    those without a row in its results.csv (with ``retry_errors`` also those whose row has an error). Reads the
    ``id`` and ``error`` columns only, so it serves campaigns and comparisons alike; a table it cannot read
    counts as empty (the campaign itself then says what is wrong with it)."""
    tasks = [Task.from_any(t) for t in tasks]
    path = Path(out_dir) / RESULTS if out_dir is not None else None
    errors: dict[str, str] = {}
    if path is not None and path.is_file():
        try:
            with path.open(newline="", encoding="utf-8") as fh:
                reader = csv.reader(fh)
                header = next(reader, [])
                if "id" in header and "error" in header:
                    i, e = header.index("id"), header.index("error")
                    for rec in reader:
                        if len(rec) == len(header):  # torn rows are skipped, as read_results does
                            errors[rec[i]] = rec[e]
        except (OSError, UnicodeDecodeError, csv.Error):
            errors = {}
    return _todo(tasks, errors, retry_errors)


def read_results(out_dir: str | Path, columns: dict = COLUMNS) -> list[dict]:
    """Rows of ``out_dir/results.csv`` (typed; a task id repeated keeps its last row; torn rows skipped).
    A file that is not such a table raises ConfigError naming it."""
    path = Path(out_dir) / RESULTS
    try:
        return _read_results(path, columns)
    except (UnicodeDecodeError, csv.Error) as exc:
        raise ConfigError(
            f"{path}: not a results table ({type(exc).__name__}: {exc}); expected a CSV this command "
            "wrote (or a new --out)"
        ) from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read it ({exc.strerror or exc})") from None


class _RowAppender:
    """Appends whole CSV rows to results.csv: each row is one ``write`` on an O_APPEND descriptor (never
    interleaved with another writer's bytes), then flushed to the OS at once."""

    def __init__(self, path: Path):
        self.fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT | getattr(os, "O_CLOEXEC", 0), 0o644)

    def writerow(self, values) -> None:
        buf = io.StringIO()
        csv.writer(buf).writerow(values)
        data = buf.getvalue().encode("utf-8")
        n = os.write(self.fd, data)
        if n != len(data):  # a short write (disk full): cut it off again, report it
            os.ftruncate(self.fd, os.lseek(self.fd, 0, os.SEEK_END) - n)
            raise OSError(errno.ENOSPC, "short write to results.csv (disk full?)")

    def close(self) -> None:
        os.close(self.fd)


def _open_results(path: Path, columns: dict = COLUMNS):
    """Appender on results.csv: header written if new; a torn last line (crash mid-write) removed."""
    if path.exists() and path.stat().st_size > 0:
        with path.open("rb+") as fh:
            data = fh.read()
            if not data.endswith(b"\n"):
                fh.truncate(data.rfind(b"\n") + 1)
        w = _RowAppender(path)
        return w, w
    w = _RowAppender(path)
    w.writerow(list(columns))
    return w, w


# -- summaries --------------------------------------------------------------------------------


def summarise(rows: list[dict]) -> dict:
    """Counts of one cell: episodes, errors, violations, contacts, collision-free and all-reached fractions.

    Safety counts include the episodes that ended early with a recorded summary (a SafetyViolation
    stops an episode and keeps its partial summary in the row); all_reached_fraction is over the
    episodes that completed."""
    ok = [r for r in rows if not r["error"]]
    n = len(ok)
    mins = [r["min_distance"] for r in rows if r["min_distance"] is not None]
    return {
        "episodes": len(rows),
        "completed": n,
        "errors": len(rows) - n,
        "error_messages": sorted({r["error"] for r in rows if r["error"]})[:10],
        "collision_free": sum(r["collision_free"] is True for r in rows),
        "unsafe_episodes": sum(r["collision_free"] is False for r in rows),
        "violations": sum(int(r["violations"] or 0) for r in rows),
        "robot_contacts": sum(int(r["robot_contacts"] or 0) for r in rows),
        "all_reached_fraction": (sum(bool(r["all_reached"]) for r in ok) / n) if n else None,
        "min_distance": min(mins) if mins else None,
        "mean_wall_seconds": (sum(r["wall_seconds"] or 0.0 for r in rows) / len(rows)) if rows else None,
    }


def _slug(cell: str) -> str:
    return re.sub(r"[^A-Za-z0-9._=-]+", "_", cell) or "_"


def _json_safe(x):
    if isinstance(x, float) and not math.isfinite(x):
        return None if math.isnan(x) else ("inf" if x > 0 else "-inf")
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_json_safe(v) for v in x]
    return x


def write_summaries(out_dir: str | Path, rows: list[dict]) -> dict:
    """summary.json of every cell into ``out_dir/summary.json`` and ``out_dir/cells/<cell>/summary.json``."""
    out_dir = Path(out_dir)
    cells: dict[str, list[dict]] = {}
    for r in rows:
        cells.setdefault(r["cell"], []).append(r)
    summaries = {c: summarise(rs) for c, rs in sorted(cells.items())}
    for c, s in summaries.items():
        d = out_dir / "cells" / _slug(c)
        d.mkdir(parents=True, exist_ok=True)
        write_text(d / "summary.json", json.dumps(_json_safe({"cell": c, **s}), indent=2, allow_nan=False) + "\n")
    write_text(out_dir / "summary.json", json.dumps(_json_safe(summaries), indent=2, allow_nan=False) + "\n")
    return summaries


# -- the campaign -----------------------------------------------------------------------------


@dataclass
class CampaignResult:
    """rows: the rows of the given tasks (results.csv order); ran / skipped: task ids; summaries per cell."""

    rows: list[dict]
    ran: list[str]
    skipped: list[str]
    summaries: dict
    out_dir: Path


def _sigterm_as_interrupt():
    """In the main thread, make SIGTERM (kill, a batch scheduler) stop the campaign like Ctrl-C: rows
    written so far are kept and the worker processes are ended. Returns the previous handler (or None)."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        return None

    def handler(signum, frame):
        raise KeyboardInterrupt(f"signal {signum}")

    return signal.signal(signal.SIGTERM, handler)


def run_campaign(
    tasks,
    out_dir: str | Path,
    workers: int | None = None,
    progress: bool = True,
    runner: Callable | None = None,
    backend=None,
    retry_errors: bool = False,
    columns: dict = COLUMNS,
    address: str | None = None,
    label: str = "campaign",
    owner_files: tuple = (RESULTS,),
    done_rows: dict | None = None,
) -> CampaignResult:
    """Run the tasks not yet in ``out_dir/results.csv``; append a row as each finishes; summarise.

    tasks: Tasks or dicts (see :class:`Task`); ids must be unique. workers: processes of the default
    local backend (None: all cores; 1: in-process). runner: ``fn(Task) -> row dict`` (default
    :func:`run_task`; must be importable for process backends). backend: "local", "serial", "ray" or an
    object with ``map(fn, tasks)`` (closed at the end). retry_errors: rerun tasks whose recorded row has an
    error. columns: the results table's columns (name -> type; default :data:`COLUMNS`, a superset of it).
    address: the Ray cluster of backend "ray" (default: a local instance with ``workers`` CPUs). label: the
    progress bar's name ("campaign", "compare").
    A KeyboardInterrupt stops the campaign, keeping the rows written so far (rerun to resume).
    One process at a time writes ``out_dir`` (:func:`lock_dir`); a second is refused with
    :class:`DirectoryLocked`. A non-empty ``out_dir`` must hold one of ``owner_files`` (a campaign's
    results.csv): the campaign never writes its files over someone else's. done_rows: task id -> the row ``runner``
    gave for it in this process already (the duration estimate's calibration, :func:`estimate.calibrate`): written
    as the first results of the tasks still to run, which are not run again.
    """
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise ConfigError(f"--out: {out_dir} exists and is not a directory, expected a campaign directory")
    with lock_dir(out_dir):
        entries = [e.name for e in out_dir.iterdir() if e.name != LOCK]
        if entries and not any(f in entries for f in owner_files):
            raise ConfigError(
                f"--out: {out_dir} is not empty and has no {' or '.join(owner_files)}, expected a new "
                "directory or one this command wrote (to resume)"
            )
        return _run_campaign(
            tasks, out_dir, workers, progress, runner, backend, retry_errors, columns, address, label, done_rows or {}
        )


def _run_campaign(tasks, out_dir, workers, progress, runner, backend, retry_errors, columns, address, label, given):
    tasks = [Task.from_any(t) for t in tasks]
    seen: set[str] = set()
    for t in tasks:
        if t.id in seen:
            raise ValueError(f"tasks: id {t.id!r} appears twice, expected unique ids")
        seen.add(t.id)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    done = {r["id"]: r for r in read_results(out_dir, columns)}
    todo = _todo(tasks, {i: r["error"] for i, r in done.items()}, retry_errors)
    todo_ids = {t.id for t in todo}
    skipped = [t.id for t in tasks if t.id not in todo_ids]
    first = [_table_row(t, given[t.id], columns) for t in todo if t.id in given]  # run already (the estimate's)
    todo = [t for t in todo if t.id not in given]
    ran: list[str] = []
    bar = None
    if progress and todo:
        from tqdm import tqdm

        bar = tqdm(total=len(tasks), initial=len(skipped), desc=f"{label} {out_dir.name}", unit="ep")
    be = get_backend(backend, workers, address) if todo else None  # (a Ray instance is started only if needed)
    fh, writer = _open_results(out_dir / RESULTS, columns)
    previous = _sigterm_as_interrupt()
    errors = 0
    try:
        if todo or first:
            for row in _chain(first, be.map(_Guarded(runner or run_task, columns), todo) if todo else ()):
                writer.writerow([_fmt(row[c]) for c in columns])
                ran.append(row["id"])
                errors += bool(row["error"])
                if bar is not None:
                    bar.update(1)
                    bar.set_postfix(errors=errors, refresh=False)
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
        fh.close()
        if bar is not None:
            bar.close()
        close = getattr(be if be is not None else backend, "close", None)
        if close:
            close()
    all_rows = read_results(out_dir, columns)
    summaries = write_summaries(out_dir, all_rows)
    want = {t.id for t in tasks}
    return CampaignResult([r for r in all_rows if r["id"] in want], ran, skipped, summaries, out_dir)


def _chain(first: list, rest) -> Iterator:
    yield from first
    yield from rest


# what "mode" means in campaigns and comparisons: the paper's controller alone, with a speed limit, guarded, and
# the saturation-aware critic (beyond the paper; it implies the guard) at the same limits. Every mode starts from
# MODE_BASE where the campaign's settings (--set, --preset, --config) give nothing: the paper's critic without limits
# or guard (the built-in robot types' defaults are the bounded critic-sat); what MODES states beats those settings
MODE_BASE: dict[str, Any] = PAPER_CONTROLLER
MODES: dict[str, dict] = {
    "paper": {},
    "vmax": {"vmax": 2.0},
    "guard": {"vmax": 2.0, "guard": True},
    "sat": {"vmax": 2.0, "method": "critic-sat"},
}
UNICYCLE_TURN_RATE_MAX = 4.0  # rad/s, with vmax for unicycles


def mode_overrides(mode: str, dynamics: str, given: Iterable[str] = ()) -> dict:
    """Config overrides of a named mode for one dynamics: MODE_BASE but the fields in ``given`` (those the
    campaign's own settings give), then the mode's own values."""
    if mode not in MODES:
        raise ValueError(f"mode: got {mode!r}, expected one of {sorted(MODES)}")
    given = set(given)
    over = {k: v for k, v in MODE_BASE.items() if k not in given}
    over.update(MODES[mode])
    from ..robots import get_robot

    if "vmax" in MODES[mode] and get_robot(dynamics).heading:
        over["turn_rate_max"] = UNICYCLE_TURN_RATE_MAX
    return over


def grid(cells: dict[str, dict], seeds: Iterable[int], **common) -> list[Task]:
    """Tasks for every cell x seed: id ``<cell>/s<seed>``, config = common | cell overrides | seed."""
    out = []
    for cell, over in cells.items():
        for s in seeds:
            out.append(Task(f"{cell}/s{s}", cell, {**common, **over, "seed": s}))
    return out
