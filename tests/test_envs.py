"""The PettingZoo / Gymnasium views: API conformance, shields, reproducibility, and the episode's ground truth."""

import numpy as np
import pytest

pytest.importorskip("pettingzoo", reason="the envs extra: pip install 'mj-saferl[envs]'")
import gymnasium
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import parallel_api_test

from mj_saferl import envs
from mj_saferl.config import ConfigError, resolve
from mj_saferl.envs.core import EnvCore, env_config
from mj_saferl.experiments.episode import run_episode

# ten robots started 0.15 m apart in a 1 m box, 1,000 control periods of 10 ms: random commands collide
DENSE = dict(robots=10, control_period=0.01, start_box=0.5, start_separation=0.15, duration=10.0)


@pytest.mark.parametrize("dynamics", ["integrator", "unicycle"])
def test_parallel_api(dynamics):
    env = envs.parallel_env(dynamics=dynamics, robots=4, duration=0.5)
    parallel_api_test(env, num_cycles=300)


@pytest.mark.parametrize("method", ["critic", "orca"])
def test_gymnasium_checker(method):
    env = gymnasium.make(envs.GYM_ID, robots=4, duration=0.5, method=method, render_mode=None)
    check_env(env.unwrapped, skip_render_check=True)
    obs, info = env.reset(seed=3)
    assert env.observation_space.contains(obs)


def _random_rollout(dynamics, shield, steps=1000, seed=0):
    env = envs.parallel_env(dynamics=dynamics, shield=shield, **DENSE)
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    lo = env.core.action_low
    cost = 0.0
    for k in range(steps):
        acts = {a: rng.uniform(lo, -lo).astype(np.float32) for a in env.agents}
        _, rew, term, trunc, infos = env.step(acts)
        cost += sum(i["cost"] for i in infos.values())
        assert all(np.isfinite(v) and v <= 0 for v in rew.values())
        if not env.agents:
            break
    return k + 1, env.summary(), cost


@pytest.mark.parametrize("dynamics", ["integrator", "unicycle"])
def test_random_actions_collide_without_shield(dynamics):
    steps, s, cost = _random_rollout(dynamics, None)
    assert steps == 1000
    assert s["violations"] > 0 and s["robot_contacts"] > 0 and cost > 0
    assert s["status"] == "completed" and s["control_steps"] == 1000


@pytest.mark.parametrize("dynamics", ["integrator", "unicycle"])
@pytest.mark.parametrize("shield", ["guard", "critic"])
def test_shielded_random_actions_are_safe(dynamics, shield):
    steps, s, cost = _random_rollout(dynamics, shield)
    assert steps == 1000
    assert s["violations"] == 0 and s["robot_contacts"] == 0 and cost == 0
    assert s["min_swept_distance"] > s["safety_distance"]
    assert s["shield"]["kind"] == shield and s["shield"]["steps"] == 1000 and s["shield"]["modified"] > 0


def test_reset_seed_reproducible():
    env = envs.parallel_env(dynamics="unicycle", robots=5, duration=1.0)

    def roll(seed):
        obs, _ = env.reset(seed=seed)
        out = [np.stack([obs[a] for a in env.possible_agents])]
        for k in range(20):
            o, *_ = env.step({a: np.array([0.5, 0.3 * (k % 3 - 1)], np.float32) for a in env.agents})
            out.append(np.stack([o[a] for a in env.possible_agents]))
        return np.array(out)

    a, b, c = roll(7), roll(7), roll(8)
    assert np.array_equal(a, b)
    assert not np.allclose(a[0], c[0])
    # seed=None continues a sequence fixed by the last given seed
    env.reset(seed=7)
    o1, _ = env.reset()
    env.reset(seed=7)
    o2, _ = env.reset()
    assert all(np.array_equal(o1[k], o2[k]) for k in o1)


def test_one_step_is_one_control_period_and_truncates_at_duration():
    env = envs.parallel_env(robots=3, control_period=0.01, duration=0.05)
    env.reset(seed=0)
    n = 0
    while env.agents:
        _, _, term, trunc, _ = env.step({a: np.zeros(2, np.float32) for a in env.agents})
        n += 1
    assert n == 5 and all(trunc.values()) and not any(term.values())
    s = env.summary()
    assert s["control_steps"] == 5 and s["steps"] == 25 and s["sim_seconds"] == pytest.approx(0.05)


def test_observation_layout():
    cfg = env_config(
        robots=3, starts=[[0, 0], [0.5, 0], [3, 0]], goals=[[2, 2], [-2, 2], [2, -2]], detection_radius=1.0
    )
    core = EnvCore(cfg, neighbours=2)
    obs = core.reset()
    assert obs.shape == (3, 2 + 2 * 5) and obs.dtype == np.float32
    assert np.allclose(obs[0, :2], [-2, -2])  # z~ = p - p^d
    assert np.allclose(obs[0, 2:7], [0.5, 0, 0, 0, 1])  # robot 1, 0.5 m to the right, at rest
    assert np.allclose(obs[0, 7:12], 0)  # robot 2 is outside R: no second row
    assert np.allclose(obs[2, 2:], 0)


def test_critic_run_by_the_env_is_the_episode():
    """Every robot left to the Config's method (the critic in the kernel): summary() equals run_episode's."""
    cfg = resolve(robots=6, duration=1.0, vmax=1.0, stop_on_violation=False)
    ref = run_episode(cfg).summary
    core = EnvCore(cfg)
    core.reset()
    none = np.zeros(cfg.robots, dtype=bool)
    while not core.truncated:
        core.step(np.zeros((cfg.robots, 2)), given=none)
    s = core.summary()
    for key in ("steps", "control_steps", "violations", "robot_contacts", "reached"):
        assert s[key] == ref[key], key
    for key in ("min_distance", "min_swept_distance", "final_max_error", "final_max_goal_distance", "sim_seconds"):
        assert s[key] == pytest.approx(ref[key], rel=1e-9), key


def test_single_robot_among_orca():
    env = gymnasium.make(envs.GYM_ID, robots=4, method="orca", learner=2, duration=0.2, shield="guard")
    obs, info = env.reset(seed=1)
    total = 0.0
    done = False
    while not done:
        obs, r, term, trunc, info = env.step(env.action_space.sample())
        total += r
        done = term or trunc
    assert trunc and total < 0 and "cost" in info
    assert env.unwrapped.summary()["method"] == "orca"


def test_bad_options_are_one_line_errors():
    with pytest.raises(ConfigError, match="shield: got 'gaurd'"):
        envs.parallel_env(shield="gaurd")
    with pytest.raises(ConfigError, match="neighbours: got -1"):
        envs.parallel_env(neighbours=-1)
    with pytest.raises(ConfigError, match="did you mean 'detection_radius'"):
        envs.parallel_env(detection_raduis=2)


def test_rgb_array_render():
    from mj_saferl.viz import render

    try:
        render.gl_backend()
    except render.RenderError as exc:
        pytest.skip(f"no OpenGL backend works here: {exc}")
    env = envs.parallel_env(robots=3, duration=0.1, render_mode="rgb_array", render_size=(160, 120))
    env.reset(seed=0)
    first = env.render()
    for _ in range(10):
        env.step({a: np.array([1.0, 0.0], np.float32) for a in env.agents})
    frame = env.render()
    assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8
    assert not np.array_equal(first, frame)


@pytest.mark.parametrize("dynamics", ["integrator", "unicycle"])
@pytest.mark.parametrize("shield", [None, "critic"])
def test_one_call_step_equals_the_python_path(dynamics, shield):
    """The one-compiled-call env step (no guard, no Python method) and the path with Python between the
    commands and the physics (the guard's) give the same observations, rewards, costs, ends and summary."""
    cfg = env_config(dynamics=dynamics, **DENSE)
    given = np.ones(cfg.robots, dtype=bool)
    given[::3] = False  # these are run by the critic in the kernel
    out = []
    for fused in (True, False):
        core = EnvCore(cfg, shield=shield)
        core.reset(seed=4)
        rng = np.random.default_rng(4)
        rows = []
        for k in range(300):
            o = core.step(
                rng.uniform(core.action_low, -core.action_low, size=(cfg.robots, 2)),
                given=None if k % 2 else given,
                fused=fused,
            )
            rows.append(np.concatenate([o[0].ravel(), o[1], o[2], o[3], core.shield_change]))
        s = core.summary()
        out.append((np.array(rows), {k: v for k, v in s.items() if "seconds" not in k}))
    assert np.array_equal(out[0][0], out[1][0])
    assert out[0][1] == out[1][1]
    assert out[0][1]["control_steps"] == 300 and (shield is None or out[0][1]["shield"]["modified"] > 0)


def test_gymnasium_registration_only_from_the_envs_package():
    """import mj_saferl registers nothing (no gymnasium import); the "module:id" form registers on the fly."""
    import subprocess
    import sys

    code = (
        "import sys, mj_saferl, gymnasium\n"
        "assert 'mj_saferl.envs' not in sys.modules and 'mj_saferl/SingleRobot-v0' not in gymnasium.registry\n"
        "env = gymnasium.make('mj_saferl.envs:mj_saferl/SingleRobot-v0', robots=3, duration=0.1)\n"
        "print(type(env.unwrapped).__name__)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "SingleRobotEnv"


def test_actions_of_any_dtype_or_layout_step_alike():
    """float32, Fortran-ordered and list actions give the float64 C-ordered step's results (float32: its own
    compiled step; strided ones: the core's one float64 buffer); a wrong shape is refused, never broadcast."""
    cfg = env_config(dynamics="integrator", **DENSE)
    rng = np.random.default_rng(7)
    lo = np.array([-cfg.vmax, -cfg.vmax])
    U = rng.uniform(lo, -lo, size=(50, cfg.robots, 2)).astype(np.float32)
    kinds = {
        "float64": lambda u: u.astype(np.float64),
        "float32": lambda u: u.copy(),
        "fortran": lambda u: np.asfortranarray(u.astype(np.float64)),
        "list": lambda u: u.tolist(),
    }
    out = {}
    for name, make in kinds.items():
        core = EnvCore(cfg)
        core.reset(seed=2)
        rows = []
        for k in range(len(U)):
            u = make(U[k])
            o = core.step(u)
            if isinstance(u, np.ndarray):
                u[...] = 99.0  # the caller's array is not kept: the next step does not see this
            rows.append(np.concatenate([o[0].ravel(), o[1], o[2], o[3]]))
        out[name] = np.array(rows)
    for name in kinds:
        assert np.array_equal(out[name], out["float64"]), name
    core = EnvCore(cfg)
    core.reset(seed=2)
    for bad in (np.zeros(2, np.float32), np.zeros((cfg.robots, 3)), np.zeros((1, 2), np.float32)):
        with pytest.raises(ValueError, match=rf"actions: got shape \({bad.shape[0]},.*expected \({cfg.robots}, 2\)"):
            core.step(bad)


def _toward_goal(obs, unicycle, speed=1.0):
    """A (2,) float32 action from an observation: straight at the goal (integrator), or forward along the heading
    and turning towards the goal (unicycle)."""
    d = -obs[:2]
    if not unicycle:
        return (speed * d / max(np.hypot(*d), 1e-9)).astype(np.float32)
    h = obs[4:6]
    return np.array([speed * max(float(h @ d), 0.2), 4.0 * float(h[0] * d[1] - h[1] * d[0])], np.float32)


def test_unicycle_starting_in_its_goal_region_is_finished_from_the_start():
    """A unicycle that starts inside its goal region leaves the scene at once: no agent from the start (it was an
    agent that could never finish: with the others gone the kernel stepped nothing and wrote log rows past its end).
    The others' arrivals then end the episode; with every robot there from the start nothing is stepped."""
    starts, goals = [[0, 0], [3, 0], [-3, 0]], [[0.5, 0], [3, 1.5], [-3, -1.5]]
    env = envs.parallel_env(dynamics="unicycle", robots=3, starts=starts, goals=goals, duration=20.0)
    obs, infos = env.reset(seed=0)
    assert env.agents == ["robot_1", "robot_2"] and list(obs) == list(infos) == env.agents
    n = 0
    while env.agents:
        obs, rew, term, trunc, _ = env.step({a: _toward_goal(obs[a], True) for a in env.agents})
        n += 1
    assert all(term.values()) and not any(trunc.values()) and n < env.core._n_ctrl  # ended by the arrivals
    s = env.summary()
    assert s["control_steps"] == n and s["reached"] == 3
    env = envs.parallel_env(dynamics="unicycle", robots=2, starts=[[0, 0], [3, 0]], goals=[[0.5, 0], [3, 0.5]])
    obs, infos = env.reset(seed=0)
    assert env.agents == [] and obs == {} and infos == {}
    with pytest.raises(RuntimeError, match="the episode has ended"):
        env.step({})


def test_dict_step_outputs_are_fresh_and_keyed_by_the_live_agents():
    """What a step hands out is not touched by the next step, and writing into it (as wrappers do) does not reach
    the next step's; a robot that reaches its goal is terminated once, then no agent."""
    env = envs.parallel_env(robots=3, starts=[[0, 0], [1, 0], [3, 0]], goals=[[0.2, 0], [1, 3], [3, 3]])
    obs, _ = env.reset(seed=0)
    first = env.step({a: np.zeros(2, np.float32) for a in env.agents})
    kept = [{a: np.array(v) for a, v in first[0].items()}, *(dict(d) for d in first[1:4])]
    info_kept = {a: dict(v) for a, v in first[4].items()}
    for a in env.agents:  # a user's (or wrapper's) writes
        first[0][a][:] = 99.0
        first[3][a] = True
        first[4][a]["episode"] = {"r": 1.0}
    second = env.step({a: np.zeros(2, np.float32) for a in env.agents})
    assert not any(second[3].values()) and all("episode" not in i for i in second[4].values())
    assert all(np.array_equal(second[0][a][:2], kept[0][a][:2]) for a in env.agents)  # at rest: the same z~
    assert all(v == {"cost": 0.0, "shield_change": 0.0} for v in info_kept.values())
    assert kept[1] == second[1] and kept[2] == second[2] == dict.fromkeys(env.agents, False)
    ends = []
    while "robot_0" in env.agents:
        o, r, term, trunc, infos = env.step({a: _toward_goal(obs[a], False) for a in env.agents})
        obs = o
        ends.append(term)
    assert ends[-1] == {"robot_0": True, "robot_1": False, "robot_2": False}
    assert env.agents == ["robot_1", "robot_2"]
    o, r, term, trunc, infos = env.step({a: np.zeros(2, np.float32) for a in env.agents})
    assert list(o) == list(r) == list(term) == list(trunc) == list(infos) == ["robot_1", "robot_2"]


def test_dict_actions_in_any_order_or_dtype_step_alike_and_bad_ones_are_refused():
    """The usual dict (every live agent, in order, float32 (2,) arrays) and the same actions in reversed order, as
    float64 or as lists give identical episodes; a (3,) and a (1,) action (6 numbers: a plain concatenate would
    reshape them into rows), a scalar or a name that is no agent are one-line errors."""
    out = []
    for form in ("usual", "reversed", "float64", "list"):
        env = envs.parallel_env(**DENSE)
        obs, _ = env.reset(seed=3)
        rng = np.random.default_rng(3)
        rows = []
        for k in range(100):
            acts = {a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.agents}
            if form == "reversed":
                acts = dict(reversed(list(acts.items())))
            elif form == "float64":
                acts = {a: v.astype(np.float64) for a, v in acts.items()}
            elif form == "list":
                acts = {a: v.tolist() for a, v in acts.items()}
            o, r, term, trunc, infos = env.step(acts)
            rows.append((np.stack(list(o.values())), list(r.values()), list(infos.values())))
        out.append(rows)
    for rows in out[1:]:
        for (o1, r1, i1), (o2, r2, i2) in zip(out[0], rows):
            assert np.array_equal(o1, o2) and r1 == r2 and i1 == i2
    env = envs.parallel_env(robots=3, duration=1.0)
    env.reset(seed=0)
    z = np.zeros(2, np.float32)
    bad = [
        ({"robot_0": np.zeros(3), "robot_1": np.zeros(1), "robot_2": z}, r"actions: got shapes \{'robot_0': \(3,\)"),
        ({"robot_0": 0.5, "robot_1": z, "robot_2": z}, r"actions: got shapes \{'robot_0': \(\)\}, expected \(2,\)"),
        ({"robot_0": z, "robot_7": z}, "actions: got an action for 'robot_7', expected agents robot_0 ... robot_2"),
    ]
    for acts, msg in bad:
        with pytest.raises(ValueError, match=msg):
            env.step(acts)
    assert env.step({a: z for a in env.agents})[1].keys() == {"robot_0", "robot_1", "robot_2"}
    held = np.stack(list(env.step({})[0].values()))  # no actions: every robot holds still
    assert np.array_equal(held, np.stack(list(env.step({"robot_1": z})[0].values())))


def test_copy_false_hands_out_views_of_the_same_episode():
    """copy=False: the same values as the default, step by step, in one observations dict kept by the env whose
    arrays the next step overwrites (a new dict only after agents finished); the API test passes on it too."""
    kw = dict(robots=3, starts=[[0, 0], [1, 0], [3, 0]], goals=[[0.2, 0], [1, 3], [3, 3]])
    env, env_v = envs.parallel_env(**kw), envs.parallel_env(**kw, copy=False)
    obs, obs_v = env.reset(seed=0)[0], env_v.reset(seed=0)[0]
    held, before = obs_v["robot_1"], obs_v["robot_1"].copy()
    ids, ended = [id(obs_v)], [False]
    while env.agents:
        acts = {a: _toward_goal(obs[a], False, 0.5) for a in env.agents}
        out, out_v = env.step(dict(acts)), env_v.step(dict(acts))
        assert list(out[0]) == list(out_v[0]) and out[1:] == out_v[1:]
        assert all(np.array_equal(out[0][a], out_v[0][a]) for a in out[0])
        obs = out[0]
        ids.append(id(out_v[0]))
        ended.append(any(out[2].values()))
    assert len(ids) > 20 and not np.array_equal(held, before)  # overwritten by the steps: the contract
    # the kept dict changes exactly after the steps in which agents finished (robot_0 first, then the others)
    changes = [k for k in range(1, len(ids) - 1) if ids[k + 1] != ids[k]]
    assert changes == [k for k in range(1, len(ids) - 1) if ended[k]] and len(changes) >= 1
    with pytest.raises(ValueError, match="copy: got 'no', expected True or False"):
        envs.parallel_env(copy="no")
    parallel_api_test(envs.parallel_env(robots=4, duration=0.5, copy=False), num_cycles=300)


def test_kernel_end_ends_the_env_episode():
    """The kernel's own end (it steps nothing) ends the env's episode instead of a loop that would not advance:
    here Config end_when_reached with every integrator within reach_tolerance of its goal from the start."""
    env = envs.parallel_env(robots=2, starts=[[0, 0], [2, 0]], goals=[[0.01, 0], [2.01, 0]], end_when_reached=True)
    env.reset(seed=0)
    assert env.agents == ["robot_0", "robot_1"]
    obs, rew, term, trunc, infos = env.step({a: np.zeros(2, np.float32) for a in env.agents})
    assert term == {"robot_0": True, "robot_1": True} and rew == {"robot_0": 0.0, "robot_1": 0.0}
    assert env.agents == [] and env.summary()["env_ended"] == "all_reached"
