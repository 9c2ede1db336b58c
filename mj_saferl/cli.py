"""``mj-saferl`` command line: thin over the library."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .config import FIELD_NAMES, PRESETS, Config, ConfigError, resolve, to_toml
from .robots import ROBOTS
from .scenarios import SCENARIOS

EXIT_EPISODE_ERRORS = 7  # campaign / compare: everything written, but some episodes raised (see results.csv `error`)


def _errors_exit(rows, out) -> int:
    """0, or EXIT_EPISODE_ERRORS with a line saying how many of the rows errored."""
    errors = sum(bool(r["error"]) for r in rows)
    if not errors:
        return 0
    print(
        f"mj-saferl: {errors} of {len(rows)} episodes ended in an error (see the `error` column of {out}/results.csv)",
        file=sys.stderr,
    )
    return EXIT_EPISODE_ERRORS


def _parse_set(items: list[str]) -> dict:
    """--set key=value pairs, values parsed as TOML (so 0.5, true, "bearing", [1, 2] all work)."""
    import tomllib

    out = {}
    for item in items:
        if "=" not in item:
            raise ConfigError(f"--set: got {item!r}, expected key=value")
        k, v = item.split("=", 1)
        k = k.strip()
        try:
            value = tomllib.loads(f"v = {v}")["v"]
        except tomllib.TOMLDecodeError:
            value = v  # a bare string
        except RecursionError:
            raise ConfigError(f"--set {k}: the value nests too deeply, expected a number, string or list") from None
        if k.startswith("method."):  # --set method.KEY=VALUE: an option of the method ([method] table)
            key = k.split(".", 1)[1]
            if key == "name":
                out["method"] = value
            elif not key:
                raise ConfigError(f"--set: got {item!r}, expected method.KEY=VALUE")
            else:
                out.setdefault("method_options", {})[key] = value
        else:
            out[k] = value
    return out


def _add_config_args(p: argparse.ArgumentParser, many: bool = False) -> None:
    p.add_argument("--config", type=Path, help="TOML scenario file (keys: the Config fields)")
    p.add_argument("--preset", choices=sorted(PRESETS), help="start from a named preset")
    if not many:
        p.add_argument(
            "--dynamics",
            help=f"robot type: {', '.join(ROBOTS)} or an import path 'package.module:ROBOT' "
            f"(default {Config.dynamics})",
        )
        p.add_argument("--robots", type=int, help=f"number of robots N (default {Config.robots})")
        p.add_argument("--seed", type=int, help=f"seeds starts, headings and W^(0) (default {Config.seed})")
        p.add_argument(
            "--scenario",
            help=f"layout generator: {', '.join(sorted(SCENARIOS))} or an import path "
            f"'package.module:layout' (default {Config.scenario})",
        )
        p.add_argument(
            "--method",
            help="controller: a registered name (see 'compare --help') or an import path "
            f"'package.module:Factory' ({_method_help()})",
        )
    p.add_argument("--duration", type=float, help=_duration_help())
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="any Config field, e.g. --set alpha=0.5, or an option of the method, e.g. "
        f"--set method.time_horizon=3 (fields: {', '.join(FIELD_NAMES)})",
    )


def _method_help() -> str:
    """The default method and limits per robot type, from the robot types' defaults."""
    per = []
    for name, rt in ROBOTS.items():
        d = rt.defaults
        limits = [f"vmax {d['vmax']:g} m/s"] if d.get("vmax") is not None else []
        limits += [f"turn_rate_max {d['turn_rate_max']:g} rad/s"] if d.get("turn_rate_max") is not None else []
        per.append(f"{name} {d.get('method', Config.method)}" + (f" at {', '.join(limits)}" if limits else ""))
    presets = " / ".join(sorted(k for k in PRESETS if k.startswith("paper-")))
    return (
        f"default: {'; '.join(per)}; other robot types {Config.method}. The paper's unbounded critic: "
        f"--preset {presets}; no limit: --set vmax=none"
    )


def _duration_help() -> str:
    per = ", ".join(f"{name} {rt.defaults.get('duration', Config.duration):g} s" for name, rt in ROBOTS.items())
    return f"simulated seconds (default: {per}; unicycles also end when every robot has arrived)"


def _overrides(args) -> dict:
    over = _parse_set(args.set)
    for k in ("robots", "seed", "duration", "scenario", "method"):
        if getattr(args, k, None) is not None:
            over[k] = getattr(args, k)
    if getattr(args, "continue_on_violation", False):
        over["stop_on_violation"] = False
    return over


def _config(args):
    over = _overrides(args)
    named = {"dynamics": getattr(args, "dynamics", None), "preset": args.preset}
    for k in named:  # --set dynamics=... / --set preset=... mean the same as the flags
        if k in over:
            v = over.pop(k)
            if named[k] is not None and v != named[k]:
                raise ConfigError(f"--set {k}: got {v!r} and --{k} {named[k]!r}, expected one of them")
            named[k] = v
    if "file" in over:
        raise ConfigError("--set file: unknown key 'file', expected --config FILE")
    return resolve(file=args.config, **named, **over)


def _add_video_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--width", type=int, default=1280, help="video width in pixels (default 1280)")
    p.add_argument("--height", type=int, default=720, help="video height in pixels (default 720)")
    p.add_argument("--fps", type=float, default=30.0, help="video frames per second (default 30)")
    p.add_argument(
        "--video-seconds",
        type=float,
        help="output length (default: real time up to 20 s, longer runs time-lapsed to 20 s)",
    )
    p.add_argument("--detection", action="store_true", help="draw the detection disc R around each robot")


def _video(run_dir: Path, args, out: Path | None = None) -> Path:
    from .viz.render import render_video

    _check_video_args(args)
    path = render_video(
        run_dir,
        out or run_dir / "video.mp4",
        width=args.width,
        height=args.height,
        fps=args.fps,
        video_seconds=args.video_seconds,
        show_detection=args.detection,
        progress=False if getattr(args, "no_progress", False) else None,
    )
    print(f"wrote {path} ({path.stat().st_size / 1e6:.2f} MB)")
    return path


def _check_video_args(args) -> None:
    from .viz.render import check_video_size

    check_video_size(args.width, args.height, args.fps, args.video_seconds, prefix="--")


def _figures(run_dir: Path) -> None:
    from .viz.figures import write_figures

    paths = write_figures(run_dir)
    print(f"wrote {len(paths)} figures: " + ", ".join(str(p) for p in paths))


def _metres(v) -> str:
    return "none (no pair)" if v is None else f"{v:.4f} m"


def cmd_run(args) -> int:
    from .core.potential import PotentialUndefined
    from .experiments.episode import run_episode
    from .safety.audit import NonFiniteError, SafetyViolation

    cfg = _config(args)
    if args.video:
        _check_video_args(args)
    if args.out is None and args.video:
        raise ConfigError("--video: given without --out, expected --out DIR to write video.mp4 into")
    if args.out is None:
        args.no_figures = True  # nothing to write them into
    code = 0
    live = _live_view(args)
    try:
        res = run_episode(
            cfg, out=args.out, overwrite=args.overwrite, progress=False if args.no_progress else None, live=live
        )
    except ConfigError as exc:  # the library names its keyword argument; here it is the flag
        raise ConfigError(str(exc).replace("overwrite=True", "--overwrite")) from None
    except (SafetyViolation, NonFiniteError, PotentialUndefined) as exc:
        recorded = getattr(exc, "result", None)  # the recorded run, attached by run_episode
        if recorded is None:
            raise
        res, code = recorded, exit_code(exc)
        print(f"mj-saferl: {exc}", file=sys.stderr)
    s = res.summary
    if s["status"] in ("non_finite",) and res.out is not None:
        print(
            f"wrote {res.out}/ (summary.json with status {s['status']!r}, log.npz up to the failure, config.toml, "
            "model.xml); no figures or video of a non-finite run"
        )
        return code
    print(
        f"{s['dynamics']} x{s['robots']} seed {s['seed']}: {s['sim_seconds']:.2f} s simulated in "
        f"{s['wall_seconds']:.2f} s; min distance {_metres(s['min_distance'])}, "
        f"min swept {_metres(s['min_swept_distance'])} "
        f"(r = {s['safety_distance']:g}), violations {s['violations']}, robot contacts {s['robot_contacts']}, "
        f"reached {s['reached']}/{s['robots']}, collision_free={s['collision_free']}"
    )
    note = _preset_note(cfg)
    if note:
        print(note)
    if res.out is not None:
        print(f"wrote {res.out}/ (summary.json, log.npz, config.toml, model.xml)")
        if not args.no_figures:
            _figures(res.out)
        if args.video:
            _video(res.out, args)
    return code


def _live_view(args):
    """run --view: MuJoCo's viewer on the running episode (checked before anything runs)."""
    if not getattr(args, "view", False):
        return None
    from .viz.viewer import LiveView

    return LiveView(speed=args.speed)


def _add_version(ap) -> None:
    from . import __version__

    ap.add_argument("--version", action="version", version=f"mj-saferl {__version__}")


def cmd_view(args) -> int:
    from .viz.viewer import check_display, view

    check_display()
    if not Path(args.run_dir).is_dir():
        raise ConfigError(f"run_dir: {args.run_dir} does not exist or is not a directory, expected a run directory")
    view(args.run_dir, speed=args.speed, loop=args.loop)
    return 0


def _add_view_args(sub, run_parser) -> None:
    """``view RUN_DIR`` and ``run --view`` (MuJoCo's interactive viewer)."""
    run_parser.add_argument(
        "--view", action="store_true", help="show the episode live in MuJoCo's interactive viewer (needs a display)"
    )
    run_parser.add_argument("--speed", type=float, default=1.0, help="--view: times real time (default 1)")
    p = sub.add_parser(
        "view",
        help="replay a run directory in MuJoCo's interactive viewer (needs a display)",
        description="Replay RUN_DIR's log.npz in its model.xml with MuJoCo's viewer at real time. "
        "Keys: space pause, +/- speed x2 / x0.5, backspace restart.",
    )
    p.add_argument("run_dir", type=Path, help="a directory written by mj-saferl run --out")
    p.add_argument("--speed", type=float, default=1.0, help="times real time (default 1)")
    p.add_argument("--loop", action="store_true", help="start again at the end (default: hold the last frame)")
    p.set_defaults(func=cmd_view)


PAPER_PRESET_DOC = "docs/reproduction.md"


def _preset_note(cfg) -> str | None:
    """The summary line's note for the paper's own parameter set (whose slow learning rate is the point)."""
    if cfg.preset is None or not cfg.preset.startswith("paper-"):
        return None
    return (
        f"note: --preset {cfg.preset} is the paper's own parameter set (Section IV: alpha = {cfg.alpha:g}, "
        f"F = {cfg.F:g}); how its results compare with the paper's figures: {PAPER_PRESET_DOC}"
    )


def cmd_render(args) -> int:
    _video(args.run_dir, args, args.out)
    return 0


def cmd_figures(args) -> int:
    from .viz.figures import write_figures

    paths = write_figures(args.run_dir, out_dir=args.out)
    print(f"wrote {len(paths)} figures: " + ", ".join(str(p) for p in paths))
    return 0


def _csv(kind, values: str, flag: str = "") -> list:
    where = f"{flag}: " if flag else ""
    try:
        out = [kind(v.strip()) for v in values.split(",") if v.strip()]
    except ValueError:
        raise ConfigError(f"{where}got {values!r}, expected a comma-separated list of {kind.__name__}") from None
    if flag and not out:
        raise ConfigError(f"{where}got {values!r}, expected one or more comma-separated values")
    return out


_CAMPAIGN_AXES = ("dynamics", "robots", "scenario", "seed")  # what the campaign's own flags vary per cell


def cmd_campaign(args) -> int:
    from .experiments.campaign import grid, mode_overrides, run_campaign

    if args.seeds < 1:
        raise ConfigError(f"--seeds: got {args.seeds}, expected >= 1")
    if args.first_seed < 0:
        raise ConfigError(f"--first-seed: got {args.first_seed}, expected >= 0")
    for k in _CAMPAIGN_AXES:
        if k in _parse_set(args.set):
            flag = {"scenario": "--scenarios", "seed": "--first-seed/--seeds"}.get(k, f"--{k}")
            raise ConfigError(f"--set {k}: the campaign sets {k} per cell, expected {flag} instead")
    from .config import explicit_nones, load_toml
    from .experiments.campaign import MODE_BASE

    common = {k: v for k, v in _overrides(args).items() if k not in _CAMPAIGN_AXES}  # (the axes: from the flags)
    given = set(common)  # the fields the campaign's settings give: the modes' MODE_BASE does not replace them
    base = None
    if args.config is not None or args.preset is not None:
        from_file = load_toml(args.config) if args.config is not None else {}
        preset = args.preset or from_file.get("preset")
        given |= set(from_file) | set(PRESETS.get(preset, {}) if isinstance(preset, str) else ())
        base = resolve(
            preset=args.preset, file=args.config, **{k: v for k, v in MODE_BASE.items() if k not in given}
        )  # (a mode starts from the paper's critic, unbounded, where the preset or file says nothing)
        common = {
            **{k: v for k, v in base.__dict__.items() if v is not None and k not in _CAMPAIGN_AXES},
            **{k: v for k, v in explicit_nones(base).items() if k not in _CAMPAIGN_AXES},
            **common,
            **(
                {"method_options": {**(base.method_options or {}), **common["method_options"]}}
                if "method_options" in common
                else {}
            ),
        }  # the options merge, key by key
        if args.preset is not None:
            common["preset"] = args.preset

    # --dynamics / --robots / --scenarios default to the preset's or config file's value, else the usual ones
    def pick(flag, from_base, default):
        return flag if flag is not None else (from_base if base is not None else default)

    dynamics = pick(args.dynamics, base and base.dynamics, "integrator")
    robots = pick(args.robots, base and str(base.robots), "10")
    scenarios = pick(args.scenarios, base and base.scenario, "paper")
    if (
        base is not None
        and base.preset is not None
        and args.dynamics is not None
        and _csv(str, args.dynamics, "--dynamics") != [base.dynamics]
    ):
        raise ConfigError(
            f"--dynamics: got {args.dynamics!r} with preset {base.preset!r} (dynamics "
            f"{base.dynamics!r}), expected the preset's dynamics or no --dynamics"
        )
    cells = {}
    for dyn in _csv(str, dynamics, "--dynamics"):
        for n in _csv(int, robots, "--robots"):
            for sc in _csv(str, scenarios, "--scenarios"):
                for mode in _csv(str, args.modes, "--modes"):
                    try:
                        over = mode_overrides(mode, dyn, given)
                    except ValueError as exc:
                        raise ConfigError(f"--modes: {exc}") from None
                    cells[cell_name(dyn, n, sc, mode)] = {"dynamics": dyn, "robots": n, "scenario": sc, **over}
    tasks = grid(cells, range(args.first_seed, args.first_seed + args.seeds), **common)
    for t in tasks[:: max(1, args.seeds)]:  # validate every cell before anything runs
        resolve(**t.config)
    be = _backend(args)
    from .experiments.campaign import run_task

    workers, first = _print_estimate(tasks, args, "campaign", runner=run_task)
    res = run_campaign(tasks, args.out, workers=workers, progress=not args.no_progress, done_rows=first, **be)
    print(f"{len(res.ran)} episodes run, {len(res.skipped)} already done; results in {args.out}/results.csv")
    for cell, s in res.summaries.items():
        print(f"  {cell}: " + ", ".join(f"{k}={_round(v)}" for k, v in s.items() if not isinstance(v, dict)))
    return _errors_exit(res.rows, args.out)


def _print_estimate(tasks, args, what: str, runner=None) -> tuple[int | None, dict]:
    """The duration estimate printed before a campaign or comparison starts (skipped with --no-estimate), of the
    episodes still to run in --out (a resumed directory's finished ones are not counted).
    Returns the worker count to run with: --workers, or (local backend, --workers not given) the automatic
    choice of :func:`~mj_saferl.experiments.estimate.plan_workers` (the cores the machine's load leaves free),
    said in one line when it is not every core; None: the backend's default (every core). And the rows of the
    tasks the estimate ran in full with ``runner`` (:func:`~mj_saferl.experiments.estimate.calibrate`), for
    run_campaign's ``done_rows``."""
    if getattr(args, "no_estimate", False) or not tasks:
        return args.workers, {}
    import os

    from .experiments.campaign import pending_tasks
    from .experiments.estimate import calibrate, describe, plan_workers

    todo = pending_tasks(tasks, args.out, getattr(args, "retry_errors", False))
    if not todo:
        print(f"{what}: all {len(tasks)} episodes are already done in {args.out}", flush=True)
        return args.workers, {}
    est = calibrate(todo, runner)
    workers = args.workers
    if workers is None and args.backend == "local":
        workers, note = plan_workers(est.remaining, what)  # (the rows the estimate ran are done)
        if note:
            print(note, flush=True)
    shown = workers or os.cpu_count() or 1
    seconds = est.seconds - est.remaining + est.remaining / shown
    print(describe(len(todo), seconds, est.cells, shown, what, done=len(tasks) - len(todo), full=est.full), flush=True)
    return workers, est.rows


def cell_name(dynamics: str, robots: int, scenario: str, mode: str) -> str:
    """A campaign cell's name, each word once: integrator-N10-paper (scenario = mode = paper),
    unicycle-N10-paper-guard."""
    return "-".join(dict.fromkeys([dynamics, f"N{robots}", scenario, mode]))


def _round(v):
    """Summary values as printed: floats to 4 significant digits."""
    return f"{v:.4g}" if isinstance(v, float) else v


def _add_backend_args(p: argparse.ArgumentParser) -> None:
    from .experiments.estimate import FULL_EPISODE_SECONDS  # (stdlib imports only)

    p.add_argument(
        "--no-estimate",
        action="store_true",
        help="skip the duration estimate printed first (a short calibration episode per cell; campaign: then the "
        f"first episode of each cell whose episodes take at most {FULL_EPISODE_SECONDS:g} s, run in full and kept "
        "as its result)",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        help="processes, or CPUs of a local Ray instance (default: local: 1, in this process, when the estimate says "
        "worker processes would not finish sooner, else all cores; ray: all cores; 1 with local: in-process)",
    )
    p.add_argument(
        "--backend",
        choices=["local", "ray"],
        default="local",
        help="local processes, or Ray (pip install 'mj-saferl[ray]')",
    )
    p.add_argument(
        "--address",
        help="--backend ray: address of a running cluster (e.g. auto, ray://head:10001); "
        "default: start a local instance",
    )


def _backend(args) -> dict:
    """run_campaign's backend arguments, checked before anything runs."""
    import importlib.util

    from .experiments.campaign import RAY_MISSING

    if args.workers is not None and args.workers < 1:
        raise ConfigError(f"--workers: got {args.workers}, expected >= 1")
    if args.backend != "ray":
        if args.address is not None:
            raise ConfigError(f"--address: got {args.address!r} with --backend {args.backend}, expected --backend ray")
        return {"backend": None}  # local processes (in-process for --workers 1)
    if importlib.util.find_spec("ray") is None:
        raise ConfigError(RAY_MISSING)
    from .experiments.campaign import check_ray_address

    check_ray_address(args.address)  # before the estimate and the episodes
    return {"backend": "ray", "address": args.address}


def cmd_compare(args) -> int:
    import shlex

    from .experiments.compare import run_compare

    def flag(name, kind=str):
        return _csv(kind, getattr(args, name), f"--{name}")

    if args.first_seed < 0:
        raise ConfigError(f"--first-seed: got {args.first_seed}, expected >= 0")
    be = _backend(args)
    from .experiments.compare import validate

    if args.seeds < 1:
        raise ConfigError(f"--seeds: got {args.seeds!r}, expected an integer >= 1")
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    # every flag checked (one line naming it) before the estimate's calibration episodes run
    tasks = validate(
        flag("methods"), flag("scenarios"), flag("robots", int), flag("dynamics"), seeds, _parse_set(args.set), args.out
    )
    workers, _ = _print_estimate(tasks, args, "compare")
    res, report = run_compare(
        flag("methods"),
        flag("scenarios"),
        flag("robots", int),
        flag("dynamics"),
        seeds=args.seeds,
        seed_start=args.first_seed,
        overrides=_parse_set(args.set),
        out=args.out,
        workers=workers,
        **be,
        progress=not args.no_progress,
        command=shlex.join(["mj-saferl", *args.argv]),
        retry_errors=args.retry_errors,
    )
    errors = sum(bool(r["error"]) for r in res.rows)
    print(
        f"{len(res.ran)} episodes run, {len(res.skipped)} already done, {errors} errors; "
        f"results in {args.out}/results.csv, report in {report}"
    )
    return _errors_exit(res.rows, args.out)


def _one_line_warnings() -> None:
    """Show AssumptionWarning and ConfigDeprecationWarning as one ``mj-saferl: warning: ...`` line (other
    warnings as Python shows them)."""
    import warnings

    from .config import AssumptionWarning
    from .methods import ConfigDeprecationWarning

    shown = warnings.showwarning
    if getattr(shown, "one_line", False):
        return

    def show(message, category, filename, lineno, file=None, line=None):
        if issubclass(category, (AssumptionWarning, ConfigDeprecationWarning)):
            print(f"mj-saferl: warning: {message}", file=sys.stderr)
        else:
            shown(message, category, filename, lineno, file, line)

    show.one_line = True  # type: ignore[attr-defined]
    warnings.showwarning = show


EXIT_CODES = {
    0: "success",
    1: "internal error (a bug; rerun with --debug and report the traceback)",
    2: "bad input: arguments, configuration, robot file, run directory, or an output directory that may not "
    "be used (or is being written by another process)",
    3: "the run stopped on a non-finite state or an undefined potential (run directory written with that status)",
    4: "safety violation (run directory written with status \"safety_violation\")",
    5: "an output could not be written (disk full, permissions, file-size limit); no partial file is left",
    6: "the environment: a missing optional package, no usable OpenGL backend or MUJOCO_GL, an unreachable Ray "
    "cluster, not enough memory",
    EXIT_EPISODE_ERRORS: "campaign / compare: everything written, but some episodes raised (results.csv `error`)",
    130: "interrupted (Ctrl-C or SIGTERM)",
}


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit code 2)."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def exit_code(exc: BaseException) -> int:
    """The documented exit code (EXIT_CODES) of an exception that ended a command."""
    name = type(exc).__name__
    mods = sys.modules
    audit, pot = mods.get("mj_saferl.safety.audit"), mods.get("mj_saferl.core.potential")
    if audit is not None and isinstance(exc, audit.SafetyViolation):
        return 4
    if (audit is not None and isinstance(exc, audit.NonFiniteError)) or (
        pot is not None and isinstance(exc, pot.PotentialUndefined)
    ):
        return 3
    if isinstance(exc, ConfigError):
        return 2
    sim, render, art, camp = (
        mods.get(m)
        for m in ("mj_saferl.sim", "mj_saferl.viz.render", "mj_saferl.artefacts", "mj_saferl.experiments.campaign")
    )
    if (sim is not None and isinstance(exc, sim.ModelError)) or (
        camp is not None and isinstance(exc, camp.DirectoryLocked)
    ):
        return 2
    if render is not None and isinstance(exc, render.RenderError):
        return 6
    if art is not None and isinstance(exc, art.WriteError):
        return 5
    if isinstance(exc, (ImportError, MemoryError)) or "MUJOCO_GL" in str(exc) or name in _ENV_ERRORS:
        return 6
    if isinstance(exc, OSError):
        return 5
    return 1


_ENV_ERRORS = ("ConnectionError", "RaySystemError", "BackendError", "EnvironmentProblem")


class EnvironmentProblem(RuntimeError):
    """The machine, not the input: an invalid MUJOCO_GL, an unreachable cluster (exit code 6)."""


def _message(exc: BaseException, code: int) -> str:
    text = " ".join(str(exc).split())
    if code == 1:
        return f"internal error: {type(exc).__name__}: {text[:300]} (rerun with --debug for the traceback)"
    if isinstance(exc, ImportError) and "pip install" not in text:
        return f"a required package is missing: {text[:200]}"
    if isinstance(exc, MemoryError):
        return f"not enough memory ({text[:200] or 'MemoryError'}); lower robots, duration or raise log_interval"
    if isinstance(exc, OSError) and not isinstance(exc, ConfigError) and code == 5 and exc.strerror:
        where = f" {exc.filename}" if exc.filename else ""
        return f"cannot write{where}: {exc.strerror}"
    return text[:500] or type(exc).__name__


def _debug_flag(argv: list[str]) -> tuple[list[str], bool]:
    """--debug anywhere before a bare '--' (or MJ_SAFERL_DEBUG=1): tracebacks are shown."""
    import os

    debug = os.environ.get("MJ_SAFERL_DEBUG", "") not in ("", "0")
    out = []
    for i, a in enumerate(argv):
        if a == "--":
            out += argv[i:]
            break
        if a == "--debug":
            debug = True
        else:
            out.append(a)
    return out, debug


def main(argv: list[str] | None = None) -> int:
    """The CLI. Every failure is one line on stderr and a documented exit code (EXIT_CODES); --debug (or
    MJ_SAFERL_DEBUG=1) shows the traceback instead."""
    import signal

    argv, debug = _debug_flag(list(sys.argv[1:] if argv is None else argv))
    previous = signal.signal(signal.SIGTERM, _sigterm) if threading_main() else None  # SIGTERM ends it like Ctrl-C
    try:
        return _main(argv)
    except SystemExit:
        raise
    except KeyboardInterrupt:
        if debug:
            raise
        print(
            "mj-saferl: interrupted; nothing partial was kept (a campaign keeps its finished rows: rerun to resume)",
            file=sys.stderr,
        )
        return 130
    except BaseException as exc:  # noqa: BLE001 - the one place that turns every failure into one line
        if debug:
            raise
        code = exit_code(exc)
        print(f"mj-saferl: error: {_message(exc, code)}", file=sys.stderr)
        return code
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _main(argv: list[str]) -> int:
    import os

    if os.environ.get("MUJOCO_GL", "").strip().lower() not in ("", "egl", "osmesa", "glfw"):
        if argv[:1] in (["run"], ["render"]):  # mujoco refuses to import with it (config, campaign... do not need it)
            raise EnvironmentProblem(
                f"MUJOCO_GL: got {os.environ['MUJOCO_GL']!r}, expected egl, osmesa or glfw (or unset)"
            )
    ap = _Parser(
        prog="mj-saferl",
        description="Distributed safe RL controller on MuJoCo robots.",
        epilog="exit codes: "
        + "; ".join(f"{k} {v}" for k, v in EXIT_CODES.items())
        + ". --debug (anywhere) shows a traceback instead of the one-line error.",
    )
    _add_version(ap)
    sub = ap.add_subparsers(dest="cmd", required=True)

    p = sub.add_parser("run", help="run one episode and write a run directory")
    _add_config_args(p)
    p.add_argument(
        "--out",
        type=Path,
        help="run directory to create (must be new or empty); without --out "
        "nothing is saved (no summary, figures or video), only the summary line",
    )
    p.add_argument("--overwrite", action="store_true", help="replace a non-empty --out")
    p.add_argument(
        "--continue-on-violation",
        action="store_true",
        help="record safety violations and go on (default: stop at the first)",
    )
    p.add_argument("--video", action="store_true", help="also write video.mp4 (MuJoCo offscreen, H.264)")
    p.add_argument("--no-figures", action="store_true", help="skip the four PNG figures")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    _add_video_args(p)
    p.set_defaults(func=cmd_run)
    _add_view_args(sub, p)

    p = sub.add_parser("render", help="make video.mp4 of a run directory again from its log.npz")
    p.add_argument("run_dir", type=Path, help="a directory written by mj-saferl run --out")
    p.add_argument("--out", type=Path, help="output file (default RUN_DIR/video.mp4)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    _add_video_args(p)
    p.set_defaults(func=cmd_render)

    p = sub.add_parser("figures", help="write the paper's four figures of a run directory")
    p.add_argument("run_dir", type=Path, help="a directory written by mj-saferl run --out")
    p.add_argument("--out", type=Path, help="output directory (default RUN_DIR)")
    p.set_defaults(func=cmd_figures)

    p = sub.add_parser("config", help="print the fully resolved configuration as TOML")
    _add_config_args(p)
    p.set_defaults(func=lambda a: print(to_toml(_config(a)), end="") or 0)

    p = sub.add_parser("campaign", help="many seeded episodes in parallel into one results table (resumable)")
    _add_config_args(p, many=True)
    p.add_argument(
        "--dynamics",
        default=None,
        help=f"comma-separated, of {', '.join(ROBOTS)} or import paths "
        "(default: the preset's / config's, else integrator)",
    )
    p.add_argument("--robots", default=None, help="comma-separated N, e.g. 10,50 (default: the config's, else 10)")
    p.add_argument(
        "--scenarios",
        default=None,
        help=f"comma-separated, of {', '.join(sorted(SCENARIOS))} (default: the config's, else paper)",
    )
    p.add_argument(
        "--modes",
        default="paper",
        help="comma-separated, of paper (the paper's critic alone, no limits), vmax (speed limit), guard (speed limit "
        "+ safety layer), sat (critic-sat at the same limit, with the guard); each starts from the critic without "
        "limits where --set / --preset / --config give nothing (not from the bounded run defaults)",
    )
    p.add_argument("--seeds", type=int, default=20, help="episodes per cell")
    p.add_argument(
        "--first-seed", type=int, default=0, help="seeds are FIRST_SEED ... FIRST_SEED + SEEDS - 1 (default 0)"
    )
    _add_backend_args(p)
    p.add_argument("--out", type=Path, required=True, help="campaign directory (rerun to resume)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_campaign)

    from .methods import METHODS

    p = sub.add_parser(
        "compare", help="every method on the same episodes: results table, report.md and plots (resumable)"
    )
    p.add_argument("--methods", default=",".join(METHODS), help=f"comma-separated, of {', '.join(METHODS)}")
    p.add_argument("--scenarios", default="paper", help=f"comma-separated, of {', '.join(SCENARIOS)}")
    p.add_argument("--robots", default="10", help="comma-separated N, e.g. 10,50")
    p.add_argument("--dynamics", default="integrator", help=f"comma-separated, of {', '.join(ROBOTS)} or import paths")
    p.add_argument("--seeds", type=int, default=20, help="episodes per method x dynamics x scenario x N")
    p.add_argument(
        "--first-seed",
        "--seed-start",
        dest="first_seed",
        type=int,
        default=0,
        help="seeds are FIRST_SEED ... FIRST_SEED + SEEDS - 1 (default 0; --seed-start is the old name)",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a Config field for every episode (default vmax=1.0, and turn_rate_max=4.0 on unicycles, "
        "stop_on_violation=false), or method.KEY=VALUE: an option given to each method that has it",
    )
    _add_backend_args(p)
    p.add_argument("--out", type=Path, required=True, help="comparison directory (rerun to resume)")
    p.add_argument("--retry-errors", action="store_true", help="on resume, also rerun the episodes that raised")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_compare)

    args = ap.parse_args(argv)
    args.argv = list(argv)  # the exact command, for reports
    _one_line_warnings()
    return args.func(args)


def threading_main() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


def _sigterm(signum, frame):
    raise KeyboardInterrupt(f"signal {signum}")


if __name__ == "__main__":
    sys.exit(main())
