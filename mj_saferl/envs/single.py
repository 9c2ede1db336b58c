"""Gymnasium single-agent view: one learning robot among robots run by any registered method."""

from __future__ import annotations

import numpy as np

try:
    import gymnasium as gym
    from gymnasium import spaces
except ImportError as exc:  # pragma: no cover
    raise ImportError(f"mj_saferl.envs needs gymnasium ({exc}); pip install 'mj-saferl[envs]'") from None

from .core import EnvCore, env_config


class SingleRobotEnv(gym.Env):
    """Robot ``learner`` takes the actions; every other robot is run by the Config's ``method`` (default the
    paper's critic, (21)/(23) in the kernel; "orca", "cbf", "potential-optimal" or any registered method).

    Observation, action, reward, ``info["cost"]`` and shield are those of robot ``learner`` in
    :class:`~mj_saferl.envs.parallel.MultiRobotParallelEnv`. terminated: the learner reached its goal
    (or the episode ended early: a sensed pair within r, or a stop on violation); truncated: at ``duration``.
    """

    metadata = {"render_modes": ["rgb_array"]}

    def __init__(
        self,
        learner: int = 0,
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
        if isinstance(learner, bool) or not isinstance(learner, (int, np.integer)) or not 0 <= learner < cfg.robots:
            raise ValueError(f"learner: got {learner!r}, expected a robot index in [0, {cfg.robots})")
        self.core = EnvCore(cfg, shield, neighbours, cost_margin)
        self.learner = int(learner)
        self.render_mode, self.render_size = render_mode, tuple(render_size)
        self.metadata = dict(self.metadata, render_fps=int(round(1.0 / cfg.control_period)))
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(self.core.obs_dim,), dtype=np.float32)
        lo = self.core.action_low.astype(np.float32)
        self.action_space = spaces.Box(lo, -lo, dtype=np.float32)
        self._u = np.zeros((cfg.robots, 2))
        self._given = np.zeros(cfg.robots, dtype=bool)
        self._given[self.learner] = True

    def reset(self, *, seed=None, options=None):
        """seed: the episode's Config seed; None draws the next one from the env's generator (Gymnasium's
        np_random, seeded by the last given seed)."""
        super().reset(seed=seed)
        ep_seed = (
            self.core.cfg.seed
            if seed is None and not hasattr(self, "_seeded")
            else (seed if seed is not None else int(self.np_random.integers(2**31)))
        )
        self._seeded = True
        obs = self.core.reset(int(ep_seed))
        return obs[self.learner], {"episode_seed": int(ep_seed)}

    def step(self, action):
        a = np.asarray(action, dtype=float).reshape(-1)
        if a.shape != (2,):
            raise ValueError(f"action: got shape {np.shape(action)}, expected (2,)")
        self._u[self.learner] = a
        obs, reward, cost, term, trunc = self.core.step(self._u, self._given)
        i = self.learner
        terminated = bool(term[i] or self.core.done[i] or self.core.ended is not None)
        info = {"cost": float(cost[i]), "shield_change": float(self.core.shield_change[i])}
        if self.core.ended is not None:
            info["ended"] = self.core.ended
        return obs[i], float(reward[i]), terminated, bool(trunc), info

    def summary(self) -> dict:
        return self.core.summary()

    def render(self):
        if self.render_mode is None:
            return None
        from .parallel import render_frame

        return render_frame(self.core, *self.render_size)


__all__ = ["SingleRobotEnv"]
