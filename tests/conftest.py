import importlib

import numpy as np
import pytest


@pytest.fixture
def rng():
    return np.random.default_rng(1234)


def _import_dotted(name: str):
    """The object a dotted public name stands for: the longest importable module, then attributes.
    LookupError saying what is missing."""
    parts = name.split(".")
    for k in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:k]))
        except ModuleNotFoundError:
            continue
        for attr in parts[k:]:
            if not hasattr(obj, attr):
                raise LookupError(f"{'.'.join(parts[:k])} has no {attr!r}")
            obj = getattr(obj, attr)
        return obj
    raise LookupError("does not import")


@pytest.fixture
def import_dotted():
    return _import_dotted
