"""PettingZoo ParallelEnv over the episode kernel: every robot an agent, one step = one control period."""

from __future__ import annotations

from itertools import repeat

import numpy as np

try:
    from gymnasium import spaces
    from pettingzoo import ParallelEnv
except ImportError as exc:  # pragma: no cover - the message is the point
    raise ImportError(f"mj_saferl.envs needs pettingzoo and gymnasium ({exc}); pip install 'mj-saferl[envs]'") from None

from .core import ENV_OPTIONS, EnvCore, env_config

AGENT_PREFIX = "robot_"
_INFO0 = {"cost": 0.0, "shield_change": 0.0}  # an agent's info without cost or shield change (copied, never handed out)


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

    copy: True (default, PettingZoo's semantics): every step's observations are a fresh dict of fresh arrays.
    False (opt-in, as Gymnasium's vector envs' ``copy=False``): ``reset`` and ``step`` return one observations
    dict kept by the env (a new one only when the live agents change) whose values are views of the env's
    observation buffer, overwritten by the next step: copy what you keep. The other four dicts are fresh either way.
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
        copy: bool = True,
        **fields,
    ):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode: got {render_mode!r}, expected None or 'rgb_array'")
        if not isinstance(copy, bool):
            raise ValueError(f"copy: got {copy!r}, expected True or False")
        cfg = env_config(config, file, **fields)
        self.core = EnvCore(cfg, shield, neighbours, cost_margin)
        self._copy = copy
        self.render_mode, self.render_size = render_mode, tuple(render_size)
        self.possible_agents = [agent_name(i) for i in range(cfg.robots)]
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        self._set_agents([])
        self._rng = None
        self.metadata = dict(self.metadata, render_fps=int(round(1.0 / cfg.control_period)))
        self._u = np.zeros((cfg.robots, 2))
        self._shielded = True  # shield_change can be > 0 (reset: a shield or the Config's guard)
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
        last given seed (or starts at the Config's). Robots that start inside their goal region (unicycles:
        they leave the scene at once) are finished from the start: not among ``agents``."""
        if seed is None:
            if self._rng is None:
                seed = self.core.cfg.seed
            else:
                seed = int(self._rng.integers(2**31))
        self._rng = np.random.default_rng(seed)
        obs = self.core.reset(int(seed))
        self._shielded = self.core.shield is not None or self.core.b.guard is not None
        done = self.core.done
        self._set_agents([a for i, a in enumerate(self.possible_agents) if not done[i]])
        return self._dict(obs) if self._copy else self._views, {a: {} for a in self.agents}

    def step(self, actions):
        """PettingZoo's parallel step: ``actions`` {agent: (2,) action} for the live agents (a live agent
        without one holds still; finished agents' actions are ignored, a name that is no agent refused). Returns
        five fresh dicts keyed by the live agents: observations (each a row of one fresh (N_live, obs_dim) array;
        with copy=False the env's kept dict of views, see the class), rewards, terminations, truncations, infos
        (a fresh {"cost", "shield_change"} dict per agent)."""
        self.core.advance(self._command(actions))  # finished robots' rows are held at 0 by the core
        return self._outputs()

    def _command(self, actions) -> np.ndarray:
        """The commands (N, 2) of the robots from the actions dict. The usual call (every live agent, in the
        order of ``agents``) takes one np.array over the values, whose shape (n, 2) checks every action at once
        (ragged or scalar values fail it); with every robot live that array goes to the core as it is (float32 or
        float64: no copy), else into the kept (N, 2) buffer. (np.array measured ~2 us a step faster than
        np.concatenate plus a length check at N = 10, the same at N = 1000: docs/performance.md.)"""
        agents = self.agents
        n = len(agents)
        if not n:  # the episode has ended (the core says so)
            return self._u
        if len(actions) == n and list(actions) == agents:
            try:
                a = np.array(list(actions.values()))
            except (TypeError, ValueError):  # ragged values: the general path says what came
                a = None
            if a is not None and a.shape == (n, 2):
                if n == self.core.N:
                    return a
                u = self._u
                u[self._rows] = a
                return u
        # any other dict: a live agent without an action holds still; finished agents' actions are ignored (the
        # core holds their rows at 0); a name that is no agent is refused, as is an action that is not (2,)
        u = self._u
        u[:] = 0.0
        if not actions:  # nobody's action: every robot holds still
            return u
        index = self._index
        for a in actions:
            if a not in index:
                raise ValueError(
                    f"actions: got an action for {a!r}, expected agents {AGENT_PREFIX}0 ... "
                    f"{AGENT_PREFIX}{self.core.N - 1}"
                )
        try:
            arr = np.asarray(list(actions.values()), dtype=float)
        except (TypeError, ValueError):
            arr = None
        if arr is None or arr.shape != (len(actions), 2):
            got = {a: np.shape(v) for a, v in actions.items() if np.shape(v) != (2,)}
            raise ValueError(f"actions: got shapes {got}, expected (2,) for every agent")
        u[[index[a] for a in actions]] = arr
        return u

    def _outputs(self):
        """PettingZoo's five dicts of the step just taken, from the core's buffers (per-agent work: one row view,
        one float, one info dict; the terminations and truncations are copies of kept dicts unless agents finished).
        """
        core = self.core
        agents = self.agents
        if len(agents) == core.N:  # every agent live: rows in order
            rew, cst = core._reward.tolist(), core._cost.tolist()
            if self._copy:  # rows of one fresh array: never a view of a buffer the next step overwrites
                observations = dict(zip(agents, core._obs.copy()))
        else:
            ids = self._rows
            rew, cst = core._reward[ids].tolist(), core._cost[ids].tolist()
            if self._copy:
                observations = dict(zip(agents, core._obs[ids]))  # (fancy indexing copies)
        if not self._copy:
            observations = self._views  # the kept dict of views of the core's buffer (copy=False)
        rewards = dict(zip(agents, rew))
        if core.ended is not None:
            terminations = self._true.copy()
        else:
            terminations = self._false.copy()  # (a dict's copy clones its table: ~3 ns an agent)
            if core.n_new:
                names = self.possible_agents
                for i in np.flatnonzero(core._newly).tolist():
                    terminations[names[i]] = True
        truncations = (self._true if core.truncated else self._false).copy()
        if self._shielded:  # a shield (or the Config's guard) may have changed the commands
            chg = core.shield_change if len(agents) == core.N else core.shield_change[self._rows]
            infos = {a: {"cost": c, "shield_change": h} for a, c, h in zip(agents, cst, chg.tolist())}
        else:  # shield_change is 0 for every robot: copies of one template, the costs set where they are 1
            infos = dict(zip(agents, map(dict.copy, repeat(_INFO0, len(agents)))))
            if 1.0 in cst:
                for a, c in zip(agents, cst):
                    if c:
                        infos[a]["cost"] = c
        if core.ended is not None or core.truncated:
            self._set_agents([])
        elif core.n_new:
            self._set_agents([a for a in agents if not terminations[a]])
        return observations, rewards, terminations, truncations, infos

    def _set_agents(self, agents) -> None:
        """The live agents, their robot rows (ascending, as possible_agents) and the kept dicts the step copies."""
        self.agents = agents
        self._rows = np.array([self._index[a] for a in agents], dtype=np.int64)
        self._false = dict.fromkeys(agents, False)
        self._true = dict.fromkeys(agents, True)
        if not self._copy:  # copy=False: the observations dict, row views of the core's buffer (reset makes it)
            obs = self.core._obs if self.core.b is not None else None
            self._views = {} if obs is None else {a: obs[self._index[a]] for a in agents}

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
    ``cost_margin``, ``render_mode``, ``render_size``, ``config``, ``file``, ``copy``) and Config fields."""
    return MultiRobotParallelEnv(**kwargs)


__all__ = ["AGENT_PREFIX", "ENV_OPTIONS", "MultiRobotParallelEnv", "agent_name", "parallel_env", "render_frame"]
