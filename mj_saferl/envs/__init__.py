"""Environment views over the same episode (scene, config, kernel) as ``mj-saferl run``.

- :func:`parallel_env` — a PettingZoo ``ParallelEnv``, every robot an agent (``robot_0 … robot_{N-1}``).
- :class:`SingleRobotEnv` — a Gymnasium ``Env``: one learning robot among robots run by a registered method;
  also ``gymnasium.make("mj_saferl/SingleRobot-v0", **options)`` after ``import mj_saferl.envs``, or
  ``gymnasium.make("mj_saferl.envs:mj_saferl/SingleRobot-v0", **options)`` with no import first.

Registration: Gymnasium 1.x has no entry-point plugin hook (``gymnasium.envs`` entry points were dropped in 1.0);
its convention is that importing the environment package registers its ids (as ``ale_py`` and
``gymnasium_robotics`` do; ``gymnasium.register_envs(mj_saferl.envs)`` marks the import as used) and the
``"module:id"`` form of ``gymnasium.make`` imports the module itself. Only ``mj_saferl.envs`` registers:
``import mj_saferl`` imports neither Gymnasium nor this package.

Both need the optional extra: ``pip install 'mj-saferl[envs]'`` (pettingzoo, gymnasium).
"""

from __future__ import annotations

from .core import ENV_DEFAULTS, SHIELDS, EnvCore, env_config

GYM_ID = "mj_saferl/SingleRobot-v0"


def parallel_env(**kwargs):
    """PettingZoo ParallelEnv (see :class:`mj_saferl.envs.parallel.MultiRobotParallelEnv`)."""
    from .parallel import parallel_env as make

    return make(**kwargs)


def __getattr__(name):
    if name in ("MultiRobotParallelEnv",):
        from . import parallel

        return getattr(parallel, name)
    if name == "SingleRobotEnv":
        from .single import SingleRobotEnv

        return SingleRobotEnv
    raise AttributeError(f"module 'mj_saferl.envs' has no attribute {name!r}")


def register() -> None:
    """Register :data:`GYM_ID` with Gymnasium (done on import when gymnasium is installed)."""
    import gymnasium

    if GYM_ID not in gymnasium.registry:
        gymnasium.register(GYM_ID, entry_point="mj_saferl.envs.single:SingleRobotEnv")


try:
    register()
except ImportError:  # gymnasium not installed: parallel_env / SingleRobotEnv say what to install when used
    pass

__all__ = [
    "ENV_DEFAULTS",
    "GYM_ID",
    "SHIELDS",
    "EnvCore",
    "MultiRobotParallelEnv",
    "SingleRobotEnv",
    "env_config",
    "parallel_env",
    "register",
]
