"""The learning law: the paper's (23) kept bit for bit, Bellman-error extrapolation (issue 12) learning W*."""
import hashlib

import numpy as np
import pytest

from mj_saferl.config import resolve
from mj_saferl.experiments.episode import run_episode

# sha256 of the log of a 2 s default episode with the paper's learning law, recorded on the commit before the
# extrapolated law existed (b12f445); the paper law must reproduce it bit for bit
PAPER_LOG_DIGEST = {
    "integrator": "38eb2292dc5b652df435175a3728e1659103ea2eaae2abbb7048d03256eba18b",
    "unicycle": "23f56a7ebb17f6aca66f3957a0149cf697fb63ff52f66e96be56dd6bce520203",
}


def log_digest(log: dict) -> str:
    h = hashlib.sha256()
    for k in sorted(log):
        a = np.ascontiguousarray(log[k])
        h.update(k.encode())
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


@pytest.mark.parametrize("dynamics", ["integrator", "unicycle"])
def test_paper_law_log_unchanged_bit_for_bit(dynamics):
    r = run_episode(resolve(dynamics=dynamics, duration=2.0, learning="paper"))
    assert log_digest(r.log) == PAPER_LOG_DIGEST[dynamics]
