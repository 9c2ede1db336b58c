"""The module paths of release 0.1 (``mj_saferl.render``, ``mj_saferl.campaign``, ...) as aliases of their
new homes in the subpackages: ``import mj_saferl.render`` gives the very module ``mj_saferl.viz.render``."""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import sys

MOVED = {
    "kernel": "core.kernel",
    "basis": "core.basis",
    "potential": "core.potential",
    "critic": "core.critic",
    "controller": "core.controller",
    "dynamics": "core.dynamics",
    "audit": "safety.audit",
    "guard": "safety.guard",
    "episode": "experiments.episode",
    "campaign": "experiments.campaign",
    "compare": "experiments.compare",
    "metrics": "experiments.metrics",
    "render": "viz.render",
    "figures": "viz.figures",
    "baselines": "methods.baselines",
}


class _Alias(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    def find_spec(self, fullname, path=None, target=None):
        pkg, _, name = fullname.partition(".")
        if pkg == "mj_saferl" and name in MOVED:
            return importlib.util.spec_from_loader(fullname, self)
        return None

    def create_module(self, spec):
        return importlib.import_module("mj_saferl." + MOVED[spec.name.split(".", 1)[1]])

    def exec_module(self, module):
        pass  # the real module ran when create_module imported it


def install() -> None:
    if not any(isinstance(f, _Alias) for f in sys.meta_path):
        sys.meta_path.insert(0, _Alias())
