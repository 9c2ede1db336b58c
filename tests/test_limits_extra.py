"""Refusals that come before any work: an unreachable Ray address, a timestep above its bound, a dense-random
layout of many robots that cannot be placed."""

import socket
import subprocess
import sys
import time

import numpy as np
import pytest

import mj_saferl
from mj_saferl.config import ConfigError
from mj_saferl.experiments.campaign import check_ray_address


def _closed_port() -> int:
    """A loopback port nothing listens on (bound, then released)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_an_unreachable_ray_address_is_one_line_at_once(tmp_path):
    port = _closed_port()
    for address in (f"127.0.0.1:{port}", f"ray://127.0.0.1:{port}"):
        with pytest.raises(
            ConfigError,
            match=r"^--address: cannot reach a Ray cluster at .*127.0.0.1:\d+.* "
            r"\(Connection refused\), expected a running one",
        ):
            check_ray_address(address)
    with pytest.raises(ConfigError, match=r"^--address: got 'nowhere', expected host:port"):
        check_ray_address("nowhere")
    check_ray_address(None)
    check_ray_address("auto")
    pytest.importorskip("ray")
    t0 = time.perf_counter()
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "mj_saferl",
            "campaign",
            "--backend",
            "ray",
            "--address",
            f"127.0.0.1:{port}",
            "--robots",
            "2",
            "--seeds",
            "1",
            "--duration",
            "0.1",
            "--out",
            str(tmp_path / "c"),
            "--no-estimate",
            "--no-progress",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2, r.stderr
    assert r.stderr.count("\n") == 1 and "cannot reach a Ray cluster" in r.stderr and "Traceback" not in r.stderr
    assert time.perf_counter() - t0 < 60  # (before: minutes of Ray's retries, then a 30-line traceback)
    assert not (tmp_path / "c").exists()


def test_a_timestep_above_the_servo_bound_is_refused():
    from mj_saferl.config import MAX_TIMESTEP
    from mj_saferl.sim import MAX_SERVO_LAG

    assert MAX_TIMESTEP == MAX_SERVO_LAG == 0.01
    with pytest.raises(ConfigError, match=r"^timestep: got 10.0, expected at most 0.01 s \(the longest velocity-servo"):
        mj_saferl.resolve(timestep=10, control_period=10)  # (before: ran, and ended non_finite)
    assert mj_saferl.resolve(timestep=0.01, control_period=0.01).timestep == 0.01


def test_a_layout_that_cannot_fit_is_refused_before_any_draw():
    from mj_saferl.scenarios.common import max_separated_points, random_starts

    # Groemer's bound is a bound: a hexagonal packing of spacing 1 in [-5, 5]^2 (126 points) stays within it
    rows = np.arange(-5.0, 5.0 + 1e-9, np.sqrt(3) / 2)
    hexa = np.array([(x, y) for k, y in enumerate(rows) for x in np.arange(-5.0 + 0.5 * (k % 2), 5.0 + 1e-9)])
    d = np.linalg.norm(hexa[:, None] - hexa[None], axis=2)
    assert d[np.triu_indices(len(hexa), 1)].min() >= 1 - 1e-12 and np.abs(hexa).max() <= 5.0
    assert len(hexa) == 126 <= max_separated_points(5.0, 1.0) < 200
    rng = np.random.default_rng(0)
    state = rng.bit_generator.state
    with pytest.raises(
        ConfigError,
        match=r"^start_box: 10000 starts 1.05 apart do not fit in \[-20, 20\]\^2 \(at most "
        r"1,752 by Groemer's packing bound\)",
    ):
        random_starts(10_000, 20.0, 1.05, rng, max_tries=2000)
    assert rng.bit_generator.state == state  # refused before a single draw
    t0 = time.perf_counter()
    with pytest.raises(ConfigError, match=r"do not fit in \[-20, 20\]\^2"):
        mj_saferl.resolve(robots=10_000, scenario="dense-random", start_box=20.0)
    assert time.perf_counter() - t0 < 60  # (before: 3.5 s of placement tries on an idle machine; now none)
