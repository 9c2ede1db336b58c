"""Time per control() call of cbf's joint (centralised, default) QP against its decentralised split, measured
alternately in one process (timings on a shared machine are noisy: compare the per-round ratios).

    python scripts/cbf_joint_timing.py [--rounds 5] [--calls 100]

Integrators, R = 1 m, r = 0.1 m, vmax = 1 m/s, a 10 ms period; random layouts (seed 100) of N = 10 robots in a
2.5 m square and N = 50 in a 6 m square, at least 0.3 m apart, goals at -p. Each call moves the layout by
0.1 mm, so the neighbour sets stay (the decentralised form keeps its solver then, as in an episode).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mj_saferl.core.potential import neighbour_pairs  # noqa: E402
from mj_saferl.methods import MethodSetup  # noqa: E402
from mj_saferl.methods.cbf import CbfMethod, CbfOptions  # noqa: E402

SIZES = ((10, 2.5), (50, 6.0))  # (N, side of the square, m)


def layout(n: int, side: float, rng: np.random.Generator) -> np.ndarray:
    """(n, 2) points uniform in the square, each more than 0.3 m from the others."""
    p: list[np.ndarray] = []
    while len(p) < n:
        q = rng.uniform(-side / 2, side / 2, 2)
        if all(np.linalg.norm(q - x) > 0.3 for x in p):
            p.append(q)
    return np.array(p)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--calls", type=int, default=100)
    a = ap.parse_args(argv)
    rng = np.random.default_rng(100)
    for n, side in SIZES:
        p = layout(n, side, rng)
        cfg = SimpleNamespace(vmax=1.0, turn_rate_max=None)
        methods = {
            joint: CbfMethod(
                MethodSetup(cfg, "integrator", -p, None, 1.0, 0.1, 0.01, 1.0, None, (), CbfOptions(joint=joint))
            )
            for joint in (True, False)
        }
        active, ratios = np.ones(n, bool), []
        for rnd in range(a.rounds):
            t = {}
            for joint, m in methods.items():
                t0 = time.perf_counter()
                for k in range(a.calls):
                    m.control(0.0, p + 1e-4 * k, None, np.zeros_like(p), active)
                t[joint] = (time.perf_counter() - t0) / a.calls
            ratios.append(t[True] / t[False])
            print(
                f"N = {n} round {rnd}: joint {t[True] * 1e3:.2f} ms, split {t[False] * 1e3:.2f} ms, ratio {ratios[-1]:.2f}"
            )
        pairs = len(neighbour_pairs(p, 1.0, active)[0])
        print(f"N = {n} ({pairs} sensed pairs): median ratio joint / split {np.median(ratios):.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
