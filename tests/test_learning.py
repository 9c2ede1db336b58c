"""The learning law: the paper's (23) kept bit for bit, Bellman-error extrapolation (issue 12) learning W*."""

import hashlib

import numpy as np
import pytest

from mj_saferl.config import PAPER_CONTROLLER, resolve
from mj_saferl.experiments.episode import run_episode

# sha256 of the log of a 2 s default episode with the paper's learning law, recorded on the commit before the
# extrapolated law existed (b12f445); the paper law must reproduce it bit for bit
PAPER_LOG_DIGEST = {
    "integrator": "38eb2292dc5b652df435175a3728e1659103ea2eaae2abbb7048d03256eba18b",
    "unicycle": "23f56a7ebb17f6aca66f3957a0149cf697fb63ff52f66e96be56dd6bce520203",
}


CRITIC = PAPER_CONTROLLER  # these test the critic's laws without limits (the default is the bounded critic-sat)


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
    r = run_episode(resolve(dynamics=dynamics, duration=2.0, learning="paper", **CRITIC))
    assert log_digest(r.log) == PAPER_LOG_DIGEST[dynamics]


def test_extrapolated_law_learns_W_star_in_one_integrator_episode():
    # one robot, no neighbours, W^(0) = 0, from an axis-aligned start where the paper law freezes at [1.08, 0, 0]
    from mj_saferl.experiments import metrics

    for law, start in (("extrapolated", [6.0, 0.0]), ("extrapolated", [-1.0, 0.5])):
        r = run_episode(resolve(robots=1, starts=[start], goals=[[0.0, 0.0]], learning=law, duration=20.0, **CRITIC))
        err = metrics.weight_error(r.log, [1.0, 0.0, 1.0])[:, 0]
        assert err[-1] < 0.01, (start, err[-1])
        assert metrics.frozen_policy_ratio(r.log["weights"][-1, 0])[0] <= 1.001
    paper = run_episode(
        resolve(robots=1, starts=[[6.0, 0.0]], goals=[[0.0, 0.0]], learning="paper", duration=20.0, **CRITIC)
    )
    assert metrics.weight_error(paper.log, [1.0, 0.0, 1.0])[-1, 0] > 0.5  # the diagnosis of issue 12


@pytest.mark.parametrize("dynamics", ["integrator", "unicycle"])
@pytest.mark.parametrize("law", ["paper", "extrapolated"])
def test_a_robots_update_reads_nothing_outside_R(dynamics, law):
    # robot 0's weights and control after several steps are bit-identical whatever the robots outside R do
    # (positions, headings, goals, weights), and differ once one of them comes inside R
    from mj_saferl.core import kernel

    rng = np.random.default_rng(3)
    n, eta = (2, 3) if dynamics == "integrator" else (4, 10)
    cfg = resolve(dynamics=dynamics, learning=law, robots=4, **CRITIC)
    from mj_saferl.core.critic import CriticParams

    P = kernel.params(
        model=kernel.INTEGRATOR if n == 2 else kernel.UNICYCLE,
        R=1.0,
        r=0.1,
        learn=True,
        dt=0.01,
        **CriticParams.from_config(cfg).kernel_params(n),
    )
    p = np.array([[0.0, 0.0], [0.5, 0.3], [3.0, 0.0], [0.0, -4.0]])
    goals = np.array([[5.0, 1.0], [-2.0, 4.0], [-5.0, 0.0], [1.0, -6.0]])
    W0 = rng.normal(0, 0.3, (4, eta))

    def run(p, goals, W0, th, steps=12):
        st = kernel.robot_state(goals=goals.copy(), W=W0.copy(), p=p.copy(), th=th.copy())
        C = kernel.counters()
        out = []
        for k in range(steps):
            C.ints[kernel.K] = k
            assert kernel.critic_step(P, st, C, kernel.workspace(4)) == kernel.RUNNING
            out.append(np.concatenate([st.u[0], st.W[0]]))
        return np.array(out)

    th = rng.uniform(-3, 3, 4)
    ref = run(p, goals, W0, th)
    p2, g2, W2, th2 = p.copy(), goals.copy(), W0.copy(), th.copy()
    p2[2], p2[3] = [2.0, 2.0], [-1.5, -1.0]  # still farther than R = 1 from robot 0
    g2[2:] += 3.0
    W2[2:] = rng.normal(0, 1.0, (2, eta))
    th2[2:] += 1.0
    np.testing.assert_array_equal(run(p2, g2, W2, th2), ref)
    p2[2] = [0.6, -0.5]  # inside R: sensed
    assert not np.array_equal(run(p2, g2, W2, th2), ref)


def test_frozen_policy_ratio_matches_the_lyapunov_cost():
    # J = z0^T X z0 with P X + X P = I + P^2 for z' = -P z (u = -P z, cost ||z||^2 + ||u||^2); worst direction
    # lam_max(X) / 1 against the closed form max (1 + lam^2) / (2 lam)
    from scipy.linalg import solve_continuous_lyapunov

    from mj_saferl.experiments import metrics

    rng = np.random.default_rng(0)
    for _ in range(20):
        A = rng.normal(size=(2, 2))
        Pm = A @ A.T + 0.2 * np.eye(2)
        W = np.array([Pm[0, 0], 2 * Pm[0, 1], Pm[1, 1]])  # V^ = z^T Pm z = w0 x^2 + w1 xy + w2 y^2
        X = solve_continuous_lyapunov(-Pm, -(np.eye(2) + Pm @ Pm))
        assert metrics.frozen_policy_ratio(W)[0] == pytest.approx(np.linalg.eigvalsh(X).max(), rel=1e-9)
    assert metrics.frozen_policy_ratio([1.0, 0.0, 1.0])[0] == 1.0
    assert metrics.frozen_policy_ratio([1.08, 0.0, 0.0])[0] == np.inf  # never acts in y


def test_learning_options_are_validated():
    from mj_saferl.config import ConfigError

    with pytest.raises(ConfigError, match="learning: got 'extrapolate'.*did you mean 'extrapolated'"):
        resolve(learning="extrapolate")
    with pytest.raises(ConfigError, match="extrapolation_points: got 0"):
        resolve(extrapolation_points=0)
    with pytest.raises(ConfigError, match="extrapolation_per_step: got 9, expected 1 .. extrapolation_points = 8"):
        resolve(extrapolation_per_step=9)
    with pytest.raises(ConfigError, match="extrapolation_radius: got -1.0"):
        resolve(extrapolation_radius=-1.0)
    assert resolve(preset="paper-integrator").learning == "paper"
