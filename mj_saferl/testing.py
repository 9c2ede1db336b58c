"""Conformance checks for extensions (the model: PettingZoo's ``parallel_api_test``).

``check_method(factory)`` builds the method for both built-in dynamics on a small seeded layout and checks
what the episode loop relies on: the :class:`~mj_saferl.methods.Method` protocol, the shape and finiteness of
u, that the rows of inactive robots are ignored (their inputs may be anything, even nan, and do not change the
active robots' commands), determinism (two fresh instances, same inputs, same u) and a JSON-serialisable
``summary()``. Raises AssertionError naming what failed.
"""

from __future__ import annotations

import json

import numpy as np

from .config import resolve
from .methods import Method, MethodSetup
from .robots import get_robot
from .scenarios import Episode, make_episode


def _setup(dynamics: str, robots: int, seed: int, options=None) -> tuple[MethodSetup, Episode]:
    from .experiments.compare import DEFAULTS, UNICYCLE_TURN_RATE_MAX  # the comparison's limits

    cfg = resolve(
        dynamics=dynamics,
        robots=robots,
        seed=seed,
        vmax=DEFAULTS["vmax"],
        turn_rate_max=UNICYCLE_TURN_RATE_MAX if get_robot(dynamics).heading else None,
    )
    ep = make_episode(cfg, 3)
    return MethodSetup(
        cfg,
        dynamics,
        ep.goals,
        ep.goal_headings,
        cfg.detection_radius,
        cfg.safety_distance,
        cfg.control_period,
        cfg.vmax,
        cfg.turn_rate_max,
        options=options,
    ), ep


def _copy(args):
    return tuple(None if a is None else a.copy() for a in args)


def check_method(
    factory, dynamics=("integrator", "unicycle"), robots: int = 6, steps: int = 5, seed: int = 0, options=None
) -> None:
    """Check ``factory(setup) -> Method`` for each dynamics; AssertionError on the first failure.
    ``options``: ``setup.options`` (default: ``factory.Options()``, the defaults of its options dataclass)."""
    if options is None and isinstance(getattr(factory, "Options", None), type):
        options = factory.Options()
    for dyn in dynamics:
        setup, ep = _setup(dyn, robots, seed, options)
        rng = np.random.default_rng(seed)
        a, b = factory(setup), factory(setup)
        assert isinstance(a, Method), (
            f"{dyn}: {type(a).__name__} has no control(t, positions, headings, velocities, active)"
        )
        p = np.array(ep.starts, dtype=np.float64)
        th = None if ep.headings is None else np.array(ep.headings, dtype=np.float64)
        active = np.ones(robots, dtype=bool)
        active[-1] = False
        history = []
        for k in range(steps):
            t = k * setup.dt
            v = rng.normal(0, 0.1, (robots, 2))
            args = (p.copy(), None if th is None else th.copy(), v.copy(), active.copy())
            history.append((t, args))
            u = np.asarray(a.control(t, *_copy(args)))
            m = get_robot(dyn).dynamics.m
            assert u.shape == (robots, m), f"{dyn}: u has shape {u.shape}, expected {(robots, m)}"
            assert np.isfinite(u[active]).all(), f"{dyn}: u of active robots is not finite at t = {t:g}: {u}"
            u2 = np.asarray(b.control(t, *_copy(args)))
            assert np.array_equal(u[active], u2[active]), f"{dyn}: two instances gave different u for the same input"
            # an inactive robot's inputs (here nan) do not reach the active robots' commands
            c = factory(setup)
            for tj, aj in history[:-1]:  # the same history, so stateful methods compare fairly
                c.control(tj, *_copy(aj))
            pn, thn, vn, _ = _copy(args)
            pn[~active], vn[~active] = np.nan, np.nan
            if thn is not None:
                thn[~active] = np.nan
            u3 = np.asarray(c.control(t, pn, thn, vn, active.copy()))
            assert np.isfinite(u3[active]).all(), f"{dyn}: nan in an inactive robot's row reached active robots' u"
            assert np.allclose(u3[active], u[active], atol=1e-9), (
                f"{dyn}: an inactive robot's state changed the active robots' commands"
            )
            # move along u (integrator: velocities; unicycle: forward speed and turn rate)
            if th is None:
                p = p + setup.dt * np.where(active[:, None], u, 0.0)
            else:
                p = p + setup.dt * (u[:, :1] * np.column_stack([np.cos(th), np.sin(th)])) * active[:, None]
                th = th + setup.dt * u[:, 1] * active
        if hasattr(a, "summary"):
            info = a.summary()
            try:
                json.dumps(info, allow_nan=False)
            except (TypeError, ValueError) as exc:
                raise AssertionError(f"{dyn}: summary() is not strict JSON: {exc}") from None
