"""The scenario registry: name -> layout function ``layout(cfg, rng) -> (starts, goals, headings)``.

A layout returns starts (N, 2) and goals (N, 2) in metres and headings (N,) radians or None (then unicycle
start headings are drawn uniformly after it). It draws every random number from ``rng`` (the episode's
``np.random.default_rng(cfg.seed)``, consumed in order: layout, then headings, then W^(0)) or from streams
it seeds from cfg.seed itself; goals must not depend on ``rng`` (validation computes them on their own).
``version`` is recorded in every Config (``scenario_version``) and summary.json: bump it whenever a change
to the generator changes the layouts of the same seeds, so that an old config.toml is refused instead of
silently running a different episode.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

import numpy as np

Layout = Callable[..., tuple]


@dataclass(frozen=True)
class Scenario:
    name: str
    layout: Layout  # (cfg, rng) -> (starts (N, 2), goals (N, 2), headings (N,) | None)
    description: str = ""
    version: int = 1
    check: Callable | None = None  # (cfg) -> None, raises ConfigError: checks before any layout is drawn
    obstacles: Callable | None = None  # (cfg) -> the scenario's static obstacles (core.obstacles.Obstacle)
    defaults: Mapping[str, Any] = field(default_factory=dict)  # Config values of this scenario unless given


SCENARIOS: dict[str, Scenario] = {}


def register_scenario(
    name: str,
    description: str = "",
    version: int = 1,
    check: Callable | None = None,
    obstacles: Callable | None = None,
    defaults: Mapping[str, Any] | None = None,
):
    """Decorator: ``@register_scenario("ring") def layout(cfg, rng): ...`` makes ``scenario = "ring"`` work
    in this process. For spawn / Ray workers name it by import path instead: ``scenario = "pkg.mod:layout"``
    (the function may carry ``version`` / ``description`` / ``check`` / ``obstacles`` / ``defaults`` attributes).
    obstacles: (cfg) -> the scenario's static obstacles; its layout must keep starts and goals clear of them.
    defaults: Config values the scenario declares (e.g. ``{"waypoints": "roadmap"}``), applied by
    ``config.resolve`` after the method's defaults and unless a preset, a file or an override gives them."""

    def deco(fn: Layout) -> Layout:
        if name in SCENARIOS and SCENARIOS[name].layout is not fn:
            raise ValueError(f"scenario: {name!r} is already registered")
        SCENARIOS[name] = Scenario(
            name,
            fn,
            description or (fn.__doc__ or name).strip().splitlines()[0],
            int(version),
            check,
            obstacles,
            dict(defaults or {}),
        )
        return fn

    return deco


def get_scenario(name: str) -> Scenario:
    """The registered scenario, or the layout function at import path "pkg.mod:function"."""
    from ..config import ConfigError, _suggest
    from ..methods import import_path, is_import_path

    if name in SCENARIOS:
        return SCENARIOS[name]
    if is_import_path(name):
        fn = import_path(name, "scenario")
        if not callable(fn):
            raise ConfigError(f"scenario: got {name!r}, which is not callable; expected layout(cfg, rng)")
        return Scenario(
            name,
            fn,
            (fn.__doc__ or name).strip().splitlines()[0],
            int(getattr(fn, "version", 1)),
            getattr(fn, "check", None),
            getattr(fn, "obstacles", None),
            dict(getattr(fn, "defaults", None) or {}),
        )
    raise ConfigError(
        f"scenario: got {name!r}{_suggest(name, SCENARIOS)}, expected one of {sorted(SCENARIOS)} "
        "or an import path 'package.module:layout'"
    )


def checked_layout(sc: Scenario, cfg, rng: np.random.Generator):
    """sc.layout(cfg, rng) with its shapes checked: (starts, goals, headings or None)."""
    from ..config import ConfigError

    out = sc.layout(cfg, rng)
    if not (isinstance(out, tuple) and len(out) == 3):
        raise ConfigError(f"scenario: {sc.name!r} returned {type(out).__name__}, expected (starts, goals, headings)")
    starts, goals, headings = out
    n = cfg.robots
    starts, goals = np.asarray(starts, dtype=float), np.asarray(goals, dtype=float)
    for what, a in (("starts", starts), ("goals", goals)):
        if a.shape != (n, 2) or not np.isfinite(a).all():
            raise ConfigError(f"scenario: {sc.name!r} gave {what} of shape {a.shape}, expected finite ({n}, 2)")
    if headings is not None:
        headings = np.asarray(headings, dtype=float)
        if headings.shape != (n,):
            raise ConfigError(f"scenario: {sc.name!r} gave headings of shape {headings.shape}, expected ({n},)")
    return starts, goals, headings
