"""Refusals that come before any work: an unreachable Ray address, a timestep above its bound, a dense-random
layout of many robots that cannot be placed."""
import socket
import subprocess
import sys
import time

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
        with pytest.raises(ConfigError, match=r"^--address: cannot reach a Ray cluster at .*127.0.0.1:\d+.* "
                                              r"\(Connection refused\), expected a running one"):
            check_ray_address(address)
    with pytest.raises(ConfigError, match=r"^--address: got 'nowhere', expected host:port"):
        check_ray_address("nowhere")
    check_ray_address(None)
    check_ray_address("auto")
    pytest.importorskip("ray")
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "mj_saferl", "campaign", "--backend", "ray", "--address",
                        f"127.0.0.1:{port}", "--robots", "2", "--seeds", "1", "--duration", "0.1",
                        "--out", str(tmp_path / "c"), "--no-estimate", "--no-progress"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stderr
    assert r.stderr.count("\n") == 1 and "cannot reach a Ray cluster" in r.stderr and "Traceback" not in r.stderr
    assert time.perf_counter() - t0 < 60   # (before: minutes of Ray's retries, then a 30-line traceback)
    assert not (tmp_path / "c").exists()
