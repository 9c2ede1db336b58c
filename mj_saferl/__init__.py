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
from .config import Config, ConfigError, PRESETS, resolve, load_toml, to_toml
from .core.controller import SafeCriticController
from .core.critic import CriticParams

_compat.install()


def run_episode(config, out=None, overwrite=False, progress=None):
    """Run one episode; see :func:`mj_saferl.episode.run_episode`."""
    from .experiments.episode import run_episode as _run

    return _run(config, out=out, overwrite=overwrite, progress=progress)


__all__ = ["Config", "ConfigError", "PRESETS", "resolve", "load_toml", "to_toml", "run_episode",
           "SafeCriticController", "CriticParams"]
__version__ = "0.1.0"
