"""mj_saferl: the distributed safe reinforcement-learning controller of "Distributed safe reinforcement
learning for multi-robot motion planning", run on teams of planar robots simulated in MuJoCo.

Script an episode::

    import mj_saferl
    cfg = mj_saferl.resolve(dynamics="integrator", robots=10, seed=0)
    result = mj_saferl.run_episode(cfg, out="runs/int-s0")
    print(result.summary["collision_free"])

MuJoCo is imported only when an episode runs: the math modules (dynamics, basis, potential, critic,
controller) are pure numpy.

Layout: ``core`` (the paper's arithmetic and the compiled kernel), ``config`` (the schema),
``scenarios`` (layouts), ``methods`` (the controller interface and the baselines), ``safety`` (audit,
guard), ``experiments`` (episode, campaign, compare, metrics), ``viz`` (video, figures), ``sim``
(the one module that touches MuJoCo), ``cli``. The module paths of 0.1 (``mj_saferl.render`` ...)
still import, as aliases of the moved modules.
"""

from . import _compat

_compat.install()

# imported on first use (PEP 562), so that ``import mj_saferl`` -- and the CLI's start-up, which installs its
# Ctrl-C / SIGTERM handling first -- does not pay for numpy, numba and the config schema up front
_LAZY = {
    "Config": ".config",
    "ConfigError": ".config",
    "PRESETS": ".config",
    "resolve": ".config",
    "load_toml": ".config",
    "to_toml": ".config",
    "SafeCriticController": ".core.controller",
    "CriticParams": ".core.critic",
}


def __getattr__(name):
    if name in _LAZY:
        import importlib

        value = getattr(importlib.import_module(_LAZY[name], __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'mj_saferl' has no attribute {name!r}")


def run_episode(config, out=None, overwrite=False, progress=None, reuse=False):
    """Run one episode; see :func:`mj_saferl.episode.run_episode`."""
    from .experiments.episode import run_episode as _run

    return _run(config, out=out, overwrite=overwrite, progress=progress, reuse=reuse)


__all__ = [
    "Config",
    "ConfigError",
    "PRESETS",
    "resolve",
    "load_toml",
    "to_toml",
    "run_episode",
    "SafeCriticController",
    "CriticParams",
]
__version__ = "0.1.0"
