"""Method comparison: every method on the same episodes (method x dynamics x scenario x N x seed).

:func:`run_compare` turns the cross product into campaign tasks (id ``<method>/<dynamics>/<scenario>/N<n>/s<seed>``,
cell = the id without the seed) and runs them with :func:`mj_saferl.campaign.run_campaign` (parallel, resumable:
a re-run skips the ids already in ``results.csv``). Each row holds the campaign columns, the method, the scenario
and :data:`mj_saferl.metrics.METRIC_COLUMNS`. Then ``report.md`` (per dynamics x N x scenario, a table of the
methods: mean +- sample std of each metric over the episodes where it is finite, plus counts) and three plots
(``success_rate.png``, ``makespan.png``, ``min_distance.png``).

Every method runs under the same limits: vmax = 1 m/s (and turn_rate_max = 4 rad/s on unicycles), safety
violations are recorded and the episode goes on (stop_on_violation = false); ``overrides`` (``--set``) change them.
"""

from __future__ import annotations

import json
import math
import shlex
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from ..artefacts import atomic_path, write_text
from .campaign import COLUMNS, RESULTS, UNICYCLE_TURN_RATE_MAX, LOCK, Task, lock_dir, run_campaign, run_task
from ..config import Config, ConfigError, resolve
from ..scenarios import SCENARIOS

# common to every method (--set overrides): the same speed limit; record violations and go on; up to 60 s,
# ending early once every robot is at its goal (integrators within reach_tolerance; unicycles leave on arrival)
DEFAULTS = {"vmax": 1.0, "stop_on_violation": False, "duration": 60.0, "end_when_reached": True}
MANIFEST = "compare.json"
REPORT = "report.md"
PLOTS = ("success_rate.png", "makespan.png", "min_distance.png")
WALL_COLUMNS = ("wall_seconds", "wall_per_sim_second")  # the columns that differ between identical runs


def metric_columns() -> dict:
    from .metrics import METRIC_COLUMNS

    return dict(METRIC_COLUMNS)


def columns() -> dict:
    """results.csv columns (name -> type): the campaign's, method, scenario, then the metrics."""
    return {**COLUMNS, "method": str, "scenario": str, **metric_columns()}


def settings(overrides: dict | None = None) -> dict:
    """The common Config overrides of every task (before the per-dynamics turn-rate default)."""
    return {**DEFAULTS, **(overrides or {})}


def task_config(method: str, dynamics: str, scenario: str, robots: int, seed: int, overrides=None) -> dict:
    over = settings(overrides)
    from ..robots import get_robot

    if get_robot(dynamics).heading:  # the same turn-rate limit for every robot type with a heading
        over = {"turn_rate_max": UNICYCLE_TURN_RATE_MAX, **over}
    if "method_options" in over:  # (--set method.KEY=VALUE) each method gets the options it declares
        over = {**over, "method_options": method_options_for(method, over["method_options"])}
    return {**over, "method": method, "dynamics": dynamics, "scenario": scenario, "robots": robots, "seed": seed}


def method_options_for(method: str, options) -> dict | None:
    """Of the options common to a comparison, those that ``method``'s own options dataclass declares."""
    import dataclasses

    from ..methods import options_type

    cls = options_type(method)
    if not isinstance(options, dict):
        return options  # (resolve says what is wrong with it)
    known = {f.name for f in dataclasses.fields(cls)} if cls is not None else set()
    return {k: v for k, v in options.items() if k in known}


def _check_method_options(methods, options) -> None:
    """Every option of ``--set method.KEY=VALUE`` is declared by at least one of the compared methods."""
    import dataclasses

    from ..methods import options_type

    if not isinstance(options, dict):
        raise ConfigError(f"method_options: got {options!r}, expected a table of options")
    known: dict[str, list[str]] = {}
    for m in methods:
        cls = options_type(m)
        for f in dataclasses.fields(cls) if cls is not None else ():
            known.setdefault(f.name, []).append(m)
    from ..config import _suggest

    for k in options:
        if k not in known:
            raise ConfigError(
                f"--set method.{k}: no compared method has this option{_suggest(k, known)}, expected "
                f"one of {sorted(known)} ({', '.join(f'{o}: {m}' for o, m in known.items())})"
            )


def compare_tasks(methods, scenarios, robots, dynamics, seeds, overrides=None) -> list[Task]:
    """The cross product as tasks, in a stable order."""
    return [
        Task(f"{m}/{d}/{sc}/N{n}/s{s}", f"{m}/{d}/{sc}/N{n}", task_config(m, d, sc, n, s, overrides))
        for d in dynamics
        for n in robots
        for sc in scenarios
        for m in methods
        for s in seeds
    ]


# -- one episode ------------------------------------------------------------------------------


def _cast(t: type, v):
    if v is None or v == "":
        return None
    return t(v) if t in (bool, int, float, str) else v


def _metrics(result) -> dict:
    from .metrics import METRIC_COLUMNS, episode_metrics
    from ..scenarios import goal_positions

    m = episode_metrics(result.log, result.summary, result.config, goal_positions(result.config))
    return {k: _cast(t, m.get(k)) for k, t in METRIC_COLUMNS.items()}


def run_compare_task(task) -> dict:
    """:func:`mj_saferl.campaign.run_task` plus the method, the scenario and the episode metrics."""
    task = Task.from_any(task)
    row = run_task(task, metrics=_metrics)
    row.update(method=task.config.get("method", "critic"), scenario=task.config.get("scenario", "paper"))
    return row


# -- validation -------------------------------------------------------------------------------


def _check_names(flag: str, values: Sequence, valid) -> None:
    if not values:
        raise ConfigError(f"{flag}: got an empty list, expected one or more of {sorted(valid)}")
    for v in values:
        if v not in valid:
            raise ConfigError(f"{flag}: got {v!r}, expected one of {sorted(valid)}")
    dup = sorted({v for v in values if list(values).count(v) > 1})
    if dup:
        raise ConfigError(f"{flag}: got {dup[0]!r} twice, expected each value once")


def _check_method_available(name: str) -> None:
    """A method's optional package must import now, not fail in every episode later."""
    import importlib

    from ..methods import method_info

    info = method_info(name)  # an import path must import now
    if isinstance(info.factory, str):
        module, _, attr = info.factory.partition(":")
        try:
            getattr(importlib.import_module(module), attr)
        except (ImportError, AttributeError) as exc:
            hint = f" (pip install 'mj-saferl[{info.extra}]')" if getattr(info, "extra", None) else ""
            raise ConfigError(f"--methods: {name!r} is not available: {exc}{hint}") from None


def check_out_dir(out: Path, settings_: dict, cols: dict) -> None:
    """out must be new, empty, or a comparison written with the same settings and columns."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out: {out} exists and is not a directory, expected a comparison directory")
    if not out.is_dir() or not any(e.name != LOCK for e in out.iterdir()):
        return
    manifest = out / MANIFEST
    if not manifest.exists():
        raise ConfigError(
            f"--out: {out} is not empty and has no {MANIFEST}, expected a new directory or one "
            "written by mj-saferl compare"
        )
    try:
        old = json.loads(manifest.read_text())["settings"]
    except (ValueError, KeyError, TypeError):
        raise ConfigError(f"--out: {manifest} is unreadable, expected a comparison manifest") from None
    if old != json.loads(json.dumps(settings_)):
        raise ConfigError(
            f"--out: {out} was run with settings {old}, got {settings_}; expected the same "
            "settings to resume (or a new --out)"
        )
    results = out / RESULTS
    if results.exists() and results.stat().st_size:
        header = results.open().readline().rstrip("\r\n").split(",")
        if header != list(cols):
            raise ConfigError(f"--out: {results} has columns {header}, expected {list(cols)}; use a new --out")


def validate(methods, scenarios, robots, dynamics, seeds, overrides, out) -> list[Task]:
    """Every argument, before anything runs (ConfigError naming the value); returns the tasks."""
    from ..robots import ROBOTS
    from ..methods import METHODS, is_import_path

    _check_names("--methods", methods, [*METHODS, *filter(is_import_path, methods)])  # or "pkg.mod:Class"
    _check_names("--scenarios", scenarios, [*SCENARIOS, *filter(is_import_path, scenarios)])
    _check_names("--dynamics", dynamics, [*ROBOTS, *filter(is_import_path, dynamics)])
    if not robots or len(set(robots)) != len(robots):
        raise ConfigError(f"--robots: got {list(robots)}, expected one or more distinct N")
    if not seeds:
        raise ConfigError("--seeds: got no seeds, expected at least 1")
    json.dumps(settings(overrides))  # the manifest must hold them
    for m in methods:
        _check_method_available(m)
    if "method_options" in (overrides or {}):
        _check_method_options(methods, overrides["method_options"])
    tasks = compare_tasks(methods, scenarios, robots, dynamics, seeds, overrides)
    for t in tasks[:: len(seeds)]:  # one Config per cell: bad --set keys and values, layouts, vmax...
        resolve(**t.config)
    check_out_dir(Path(out), settings(overrides), columns())
    return tasks


# -- the comparison ---------------------------------------------------------------------------


def command_line(methods, scenarios, robots, dynamics, seeds, overrides, out) -> str:
    """An equivalent ``mj-saferl compare`` command (for calls from Python)."""
    s = list(seeds)
    parts = [
        "mj-saferl",
        "compare",
        "--methods",
        ",".join(methods),
        "--scenarios",
        ",".join(scenarios),
        "--robots",
        ",".join(map(str, robots)),
        "--dynamics",
        ",".join(dynamics),
        "--seeds",
        str(len(s)),
        "--seed-start",
        str(s[0] if s else 0),
    ]
    for k, v in (overrides or {}).items():
        if k == "method_options" and isinstance(v, dict):
            parts += [x for o, ov in v.items() for x in ("--set", f"method.{o}={json.dumps(ov)}")]
        else:
            parts += ["--set", f"{k}={json.dumps(v)}"]
    return shlex.join(parts + ["--out", str(out)])


def run_compare(
    methods,
    scenarios,
    robots,
    dynamics,
    seeds: int = 20,
    seed_start: int = 0,
    overrides=None,
    out="runs/compare",
    workers: int | None = None,
    backend: str | None = None,
    address: str | None = None,
    progress: bool = True,
    command: str | None = None,
    runner: Callable | None = None,
    retry_errors: bool = False,
):
    """Validate, run what is not in ``out/results.csv`` yet, write the report and the plots.

    backend: None or "local" (processes; workers=1 runs in this process), or "ray" (address: a running
    cluster, else a local instance with ``workers`` CPUs). runner: the per-task function (tests).
    retry_errors: also rerun the tasks whose recorded row has an error.
    Returns (CampaignResult, path of report.md).
    """
    if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1:
        raise ConfigError(f"--seeds: got {seeds!r}, expected an integer >= 1")
    seed_list = list(range(seed_start, seed_start + seeds))
    methods, scenarios, dynamics, robots = list(methods), list(scenarios), list(dynamics), list(robots)
    tasks = validate(methods, scenarios, robots, dynamics, seed_list, overrides, out)
    out = Path(out)
    command = command or command_line(methods, scenarios, robots, dynamics, seed_list, overrides, out)
    with lock_dir(out):  # one writer per directory, from the manifest to the report
        check_out_dir(out, settings(overrides), columns())  # again, under the lock
        return _run_compare(tasks, out, command, overrides, workers, backend, address, progress, runner, retry_errors)


def _run_compare(tasks, out, command, overrides, workers, backend, address, progress, runner, retry_errors):
    manifest = out / MANIFEST
    commands = json.loads(manifest.read_text()).get("commands", []) if manifest.exists() else []
    write_text(
        manifest, json.dumps({"settings": settings(overrides), "commands": commands + [command]}, indent=2) + "\n"
    )
    res = run_campaign(
        tasks,
        out,
        workers=workers,
        progress=progress,
        runner=runner or run_compare_task,
        backend=None if backend == "local" else backend,
        address=address,
        columns=columns(),
        retry_errors=retry_errors,
        label="compare",
        owner_files=(RESULTS, MANIFEST),
    )
    report = write_report(out, res.rows, tasks, command, settings(overrides))
    return res, report


# -- report -----------------------------------------------------------------------------------


def _finite(rows, col) -> np.ndarray:
    v = [r[col] for r in rows if isinstance(r.get(col), (int, float)) and not isinstance(r.get(col), bool)]
    a = np.asarray(v, dtype=float)
    return a[np.isfinite(a)]


def _mean_std(rows, col) -> str:
    a = _finite(rows, col)
    if a.size == 0:
        return "–"
    s = f"{a.mean():.4g} ± {a.std(ddof=1):.2g}" if a.size > 1 else f"{a.mean():.4g}"
    return s if a.size == len(rows) else f"{s} (n={a.size})"


def _count(rows, pred) -> int:
    return sum(1 for r in rows if pred(r))


def _groups(rows, tasks):
    """{(dynamics, N, scenario): {method: rows}} in task order (labels from the tasks: error rows too)."""
    config = {t.id: t.config for t in tasks}
    out: dict[tuple, dict[str, list]] = {}
    for t in tasks:
        out.setdefault((t.config["dynamics"], t.config["robots"], t.config["scenario"]), {})
    for r in rows:
        c = config[r["id"]]
        out[(c["dynamics"], c["robots"], c["scenario"])].setdefault(c["method"], []).append(r)
    return [(k, g) for k, g in out.items() if g]


def write_report(out, rows, tasks, command: str, common: dict) -> Path:
    """report.md and the three plots of the rows of the given tasks."""
    out = Path(out)
    metrics = metric_columns()
    groups = _groups(rows, tasks)
    methods = list(dict.fromkeys(t.config["method"] for t in tasks))
    lines = [
        "# Method comparison",
        "",
        f"Command: `{command}`",
        "",
        "Common settings for every method: "
        + ", ".join(f"{k} = {json.dumps(v)}" for k, v in common.items())
        + (
            f"; unicycles also turn_rate_max = {UNICYCLE_TURN_RATE_MAX:g} rad/s"
            if "turn_rate_max" not in common
            else ""
        )
        + ". Safety violations are recorded and the episode goes on unless stop_on_violation = true.",
        "",
        f"{len(rows)} episodes. Numbers: mean ± sample std over the episodes where the metric is finite "
        "((n=k) when fewer than all); yes/no metrics as counts. success = episodes that met the success "
        "criterion of mj_saferl.metrics; violations = episodes with at least one safety violation (total in "
        "brackets); errors = episodes that raised (see results.csv `error`).",
        "",
        "Plots: " + ", ".join(f"[{p}]({p})" for p in PLOTS),
        "",
    ]
    for (d, n, sc), g in groups:
        ms = [m for m in methods if m in g]
        lines += [f"## {d}, N = {n}, {sc}", "", "| | " + " | ".join(ms) + " |", "|---" * (len(ms) + 1) + "|"]

        def row(label, fn):
            lines.append(f"| {label} | " + " | ".join(fn(g[m]) for m in ms) + " |")

        row("episodes", lambda rs: str(len(rs)))
        row("success", lambda rs: f"{_count(rs, lambda r: r.get('success') is True)}/{len(rs)}")
        row(
            "violations",
            lambda rs: (
                f"{_count(rs, lambda r: (r['violations'] or 0) > 0)} [{sum(int(r['violations'] or 0) for r in rs)}]"
            ),
        )
        row("deadlocks", lambda rs: f"{_count(rs, lambda r: r.get('deadlock') is True)}")
        row("errors", lambda rs: f"{_count(rs, lambda r: bool(r['error']))}")
        for k, t in metrics.items():
            if k in ("success", "deadlock", "violations"):
                continue
            if t is bool:
                row(k, lambda rs, k=k: f"{_count(rs, lambda r: r.get(k) is True)}/{len(rs)}")
            else:
                row(k, lambda rs, k=k: _mean_std(rs, k))
        errs = sorted({r["error"] for m in ms for r in g[m] if r["error"]})
        if errs:
            lines += ["", "Errors: " + "; ".join(f"`{e}`" for e in errs[:5])]
        lines.append("")
    path = out / REPORT
    write_text(path, "\n".join(lines))
    r = common.get("safety_distance", Config.safety_distance)
    _plot(
        out / PLOTS[0],
        groups,
        methods,
        "success rate",
        lambda rs: _count(rs, lambda x: x.get("success") is True) / len(rs),
        bars=True,
    )
    _plot(out / PLOTS[1], groups, methods, "makespan, s (finite only)", lambda rs: _finite(rs, "makespan"))
    _plot(
        out / PLOTS[2],
        groups,
        methods,
        "min distance, m",
        lambda rs: _finite(rs, "min_distance"),
        hline=(r, f"r = {r:g}"),
    )
    return path


def _plot(path: Path, groups, methods, ylabel: str, values: Callable, bars: bool = False, hline=None) -> None:
    """One panel per dynamics x N x scenario; in each, a bar (bars) or a box plot of values(rows) per method."""
    from matplotlib.figure import Figure

    k = max(1, len(groups))
    ncols = min(4, k)
    nrows = math.ceil(k / ncols)
    fig = Figure(figsize=(3.2 * ncols + 0.5, 3.0 * nrows + 0.6), layout="constrained")
    axes = np.atleast_1d(fig.subplots(nrows, ncols, squeeze=False)).ravel()
    colors = {m: f"C{i}" for i, m in enumerate(methods)}
    for ax, ((d, n, sc), g) in zip(axes, groups):
        ms = [m for m in methods if m in g]
        x = np.arange(len(ms))
        if bars:
            ax.bar(x, [values(g[m]) for m in ms], color=[colors[m] for m in ms])
            ax.set_ylim(0, 1.05)
        else:
            data = [values(g[m]) for m in ms]
            for i, (m, v) in enumerate(zip(ms, data)):
                if v.size:
                    ax.boxplot([v], positions=[i], widths=0.6, showfliers=False, medianprops={"color": colors[m]})
                    jitter = np.random.default_rng(i).uniform(-0.15, 0.15, v.size)
                    ax.plot(i + jitter, v, ".", color=colors[m], alpha=0.6, ms=4)
                else:
                    ax.text(i, 0.5, "none", ha="center", transform=ax.get_xaxis_transform(), color="0.5")
            if hline is not None:
                ax.axhline(hline[0], color="red", ls="--", lw=1, label=hline[1])
                ax.legend(fontsize=7, loc="best")
        ax.set_xticks(x, ms, rotation=35, ha="right", rotation_mode="anchor", fontsize=8)
        ax.set_xlim(-0.6, len(ms) - 0.4)
        ax.set_title(f"{d}, N={n}, {sc}", fontsize=9)
        ax.set_ylabel(ylabel, fontsize=8)
        ax.grid(axis="y", alpha=0.3)
    for ax in axes[len(groups) :]:
        ax.set_visible(False)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)


__all__ = ["run_compare", "compare_tasks", "run_compare_task", "write_report", "columns", "DEFAULTS", "WALL_COLUMNS"]
