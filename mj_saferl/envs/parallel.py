"""PettingZoo ParallelEnv over the episode kernel: every robot an agent, one step = one control period."""

from __future__ import annotations

import numpy as np

try:
    from gymnasium import spaces
    from pettingzoo import ParallelEnv
except ImportError as exc:  # pragma: no cover - the message is the point
    raise ImportError(f"mj_saferl.envs needs pettingzoo and gymnasium ({exc}); pip install 'mj-saferl[envs]'") from None

from .core import ACC_STEPS, ENV_OPTIONS, EnvCore, env_config

AGENT_PREFIX = "robot_"


def agent_name(i: int) -> str:
    return f"{AGENT_PREFIX}{i}"


class MultiRobotParallelEnv(ParallelEnv):
    """The paper's scene as a PettingZoo ParallelEnv.

    Agents ``robot_0 … robot_{N-1}``. Observation (per agent, float32 Box): its own error z~_i (integrator
    (x, y); unicycle (x, y, cos th - cos th^d, sin th - sin th^d) and its heading (cos th, sin th)), then its
    K nearest neighbours inside the detection radius R as (relative position, relative velocity, valid)
    rows (K = ``neighbours``). Action: the velocity command within the actuator limits (integrator
    (v_x, v_y), scaled onto the disc ||u|| <= vmax; unicycle (v, omega)). Reward: -(||z~_i||^2 + ||u_i||^2)·dt,
    the paper's running cost over the period. ``infos[agent]["cost"]``: 1 when a neighbour is within
    r + cost_margin (Safety-Gymnasium style), ``["shield_change"]``: ||u_applied - u_action|| from the shield.
    Termination: the agent reached its goal (integrator: within reach_tolerance, then it holds still;
    unicycle: entered the goal region and left the scene, Section IV-B). Truncation: at ``duration``.

    shield: None | "guard" | "critic" (see :class:`~mj_saferl.envs.core.EnvCore`). ``summary()`` gives
    summary.json's fields for the episode so far; ``render()`` (render_mode="rgb_array") draws the episode
    so far with the project's renderer.
    """

    metadata = {"name": "mj_saferl_v0", "render_modes": ["rgb_array"], "is_parallelizable": True}

    def __init__(
        self,
        shield: str | None = None,
        neighbours: int = 4,
        cost_margin: float = 0.0,
        render_mode: str | None = None,
        render_size: tuple[int, int] = (640, 480),
        config=None,
        file=None,
        **fields,
    ):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode: got {render_mode!r}, expected None or 'rgb_array'")
        cfg = env_config(config, file, **fields)
        self.core = EnvCore(cfg, shield, neighbours, cost_margin)
        self.render_mode, self.render_size = render_mode, tuple(render_size)
        self.possible_agents = [agent_name(i) for i in range(cfg.robots)]
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        self._set_agents([])
        self._rng = None
        self.metadata = dict(self.metadata, render_fps=int(round(1.0 / cfg.control_period)))
        self._u = np.zeros((cfg.robots, 2))
        self._obs_space = spaces.Box(-np.inf, np.inf, shape=(self.core.obs_dim,), dtype=np.float32)
        lo = self.core.action_low.astype(np.float32)
        self._act_space = spaces.Box(lo, -lo, dtype=np.float32)

    @property
    def config(self):
        return self.core.cfg

    def observation_space(self, agent):
        return self._obs_space

    def action_space(self, agent):
        return self._act_space

    def reset(self, seed=None, options=None):
        """seed: the episode's Config seed (starts, headings, W^(0)); None continues the seed sequence of the
        last given seed (or starts at the Config's)."""
        if seed is None:
            if self._rng is None:
                seed = self.core.cfg.seed
            else:
                seed = int(self._rng.integers(2**31))
        self._rng = np.random.default_rng(seed)
        obs = self.core.reset(int(seed))
        self._set_agents(list(self.possible_agents))
        return self._dict(obs), {a: {} for a in self.agents}

    def step(self, actions):
        core = self.core
        u = self._u
        agents = self.agents
        if actions:
            if len(actions) == len(agents) and list(actions) == agents:  # the usual call: every live agent, in order
                try:
                    u[self._rows if len(agents) < len(u) else slice(None)] = np.concatenate(
                        list(actions.values())
                    ).reshape(len(agents), 2)
                except ValueError:  # not (2,) arrays: the general path's shape check says what came
                    u[self._rows] = np.asarray(list(actions.values()), dtype=float).reshape(len(agents), 2)
            else:
                u[:] = 0.0  # a live agent without an action holds still
                index = self._index
                u[[index[a] for a in actions]] = np.asarray(list(actions.values()), dtype=float).reshape(
                    len(actions), 2
                )
        else:
            u[:] = 0.0
        core.advance(u)  # finished robots' rows are held at 0 by the core
        # the API's dicts, built with as little Python per agent as possible (at N = 10 they cost more than the
        # physics): one fresh obs array whose rows are the agents' observations (no view of a buffer the next
        # step overwrites), every other value a Python float / bool from one .tolist()
        ended, trunc = core.ended is not None, core.truncated
        if len(agents) == core.N:  # every agent live: rows in order
            observations = dict(zip(agents, core._obs.copy()))
            rew, cst = core._reward.tolist(), core._cost.tolist()
            te, chg = core._newly, core.shield_change
        else:
            ids = self._rows
            observations = dict(zip(agents, core._obs[ids]))  # (fancy indexing copies)
            rew, cst = core._reward[ids].tolist(), core._cost[ids].tolist()
            te, chg = core._newly[ids], core.shield_change[ids]
        rewards = dict(zip(agents, rew))
        if ended:
            terminations = dict.fromkeys(agents, True)
        elif core.n_new:
            terminations = dict(zip(agents, te.tolist()))
        else:  # nobody finished in this period
            terminations = dict.fromkeys(agents, False)
        truncations = dict.fromkeys(agents, trunc)
        if core.shield_acc[ACC_STEPS]:
            infos = {a: {"cost": c, "shield_change": h} for a, c, h in zip(agents, cst, chg.tolist())}
        else:  # no shield has changed a command: shield_change is 0 for every robot
            infos = {a: {"cost": c, "shield_change": 0.0} for a, c in zip(agents, cst)}
        if ended or trunc:
            self._set_agents([])
        elif core.n_new:
            self._set_agents([a for a in agents if not terminations[a]])
        return observations, rewards, terminations, truncations, infos

    def _set_agents(self, agents) -> None:
        """The live agents and their robot rows (ascending, as possible_agents)."""
        self.agents = agents
        self._rows = np.array([self._index[a] for a in agents], dtype=np.int64)

    def step_arrays(self, u: np.ndarray):
        """The batched form of step: u (N, 2) for every robot; returns (obs (N, obs_dim), reward (N,), cost (N,),
        terminated (N,), truncated) without the per-agent dicts (rows of finished robots are ignored)."""
        out = self.core.step(u)
        if self.core.ended is not None or out[4]:
            self._set_agents([])
        elif self.core.n_new:
            done = self.core.done
            self._set_agents([a for a in self.agents if not done[self._index[a]]])
        return out

    def _dict(self, obs):
        return {a: obs[self._index[a]] for a in self.agents}

    def summary(self) -> dict:
        return self.core.summary()

    def render(self):
        if self.render_mode is None:
            return None
        return render_frame(self.core, *self.render_size)

    def close(self):
        pass


def render_frame(core: EnvCore, width: int, height: int) -> np.ndarray:
    """The current state of the episode so far drawn by the project's renderer, (height, width, 3) uint8."""
    from ..viz.render import ReplayRenderer

    res = core.result()
    with ReplayRenderer(res, width=width, height=height) as r:
        return r.render(float(res.log["time"][-1]))


def parallel_env(**kwargs) -> MultiRobotParallelEnv:
    """A :class:`MultiRobotParallelEnv`; keyword arguments are its options (``shield``, ``neighbours``,
    ``cost_margin``, ``render_mode``, ``render_size``, ``config``, ``file``) and Config fields."""
    return MultiRobotParallelEnv(**kwargs)


__all__ = ["AGENT_PREFIX", "ENV_OPTIONS", "MultiRobotParallelEnv", "agent_name", "parallel_env", "render_frame"]
