"""``mj-saferl`` command line: thin over the library."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .scenario import FIELD_NAMES, PRESETS, ConfigError, resolve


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
            out[k] = tomllib.loads(f"v = {v}")["v"]
        except tomllib.TOMLDecodeError:
            out[k] = v  # a bare string
    return out


def _add_run_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", type=Path, help="TOML scenario file (keys: the Config fields)")
    p.add_argument("--preset", choices=sorted(PRESETS), help="start from a named preset")
    p.add_argument("--dynamics", choices=["integrator", "unicycle"])
    p.add_argument("--robots", type=int, help="number of robots N")
    p.add_argument("--seed", type=int)
    p.add_argument("--duration", type=float, help="simulated seconds")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help=f"any Config field, e.g. --set alpha=0.5 (fields: {', '.join(FIELD_NAMES)})")


def _config(args):
    over = _parse_set(args.set)
    for k in ("robots", "seed", "duration"):
        if getattr(args, k) is not None:
            over[k] = getattr(args, k)
    return resolve(dynamics=args.dynamics, preset=args.preset, file=args.config, **over)


def cmd_run(args) -> int:
    from .episode import run_episode

    cfg = _config(args)
    res = run_episode(cfg, out=args.out, overwrite=args.overwrite, progress=False if args.no_progress else None)
    s = res.summary
    print(f"{s['dynamics']} x{s['robots']} seed {s['seed']}: {s['sim_seconds']:.2f} s simulated in "
          f"{s['wall_seconds']:.2f} s; min distance {s['min_distance']:.4f} m (r = {s['safety_distance']:g}), "
          f"robot contacts {s['robot_contacts']}, reached {s['reached']}/{s['robots']}, "
          f"collision_free={s['collision_free']}")
    if res.out is not None:
        print(f"wrote {res.out}/ (summary.json, log.npz, config.toml, model.xml)")
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="mj-saferl", description="Distributed safe RL controller on MuJoCo robots.")
    sub = ap.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("run", help="run one episode and write a run directory")
    _add_run_args(p)
    p.add_argument("--out", type=Path, help="run directory to create (must be new or empty)")
    p.add_argument("--overwrite", action="store_true", help="replace a non-empty --out")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_run)
    p = sub.add_parser("config", help="print the fully resolved configuration as TOML")
    _add_run_args(p)
    p.set_defaults(func=lambda a: print(__import__("mj_saferl.scenario", fromlist=["to_toml"]).to_toml(_config(a)),
                                        end="") or 0)
    args = ap.parse_args(argv)
    try:
        return args.func(args)
    except ConfigError as exc:
        print(f"mj-saferl: error: {exc}", file=sys.stderr)
        return 2
    except Exception as exc:  # model errors and other one-line failures
        from .sim import ModelError

        if isinstance(exc, ModelError):
            print(f"mj-saferl: error: {exc}", file=sys.stderr)
            return 2
        raise


if __name__ == "__main__":
    sys.exit(main())
