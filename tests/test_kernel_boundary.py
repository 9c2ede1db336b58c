"""The kernel's typed boundary: every field of every group reaches the compiled code, and the builders
give one compiled signature whatever Python types the Config holds."""

import ast
import inspect
import pickle
import typing

import numpy as np
import pytest

from mj_saferl.core import kernel

GROUPS = [kernel.Params, kernel.MjViews, kernel.RobotState, kernel.Counters, kernel.Logs]


def _attributes_read_in_jitted_functions() -> set[str]:
    """Attributes read in the @njit / @compiled_only functions and in the closures that the per-variant factories (``*_variant``,
    ``*_for``: numba compiles what they return) define."""
    tree = ast.parse(inspect.getsource(kernel))
    read = set()
    for node in tree.body:
        if not isinstance(node, ast.FunctionDef):
            continue
        if any(("njit" in ast.unparse(d) or "compiled_only" in ast.unparse(d)) for d in node.decorator_list):
            compiled = [node]
        elif node.name.endswith(("_variant", "_for")):
            compiled = [sub for sub in ast.walk(node) if isinstance(sub, ast.FunctionDef) and sub is not node]
        else:
            continue
        for fn in compiled:
            for sub in ast.walk(fn):
                if isinstance(sub, ast.Attribute) and isinstance(sub.value, ast.Name):
                    read.add(sub.attr)
    return read


@pytest.mark.parametrize("group", GROUPS, ids=lambda g: g.__name__)
def test_every_field_is_read_by_the_kernel(group):
    read = _attributes_read_in_jitted_functions()
    if group is kernel.Counters:  # unpacked as a whole: ist, fst = C.ints, C.floats
        assert {"ints", "floats"} <= read
        return
    if group is kernel.Params:  # these choose the compiled variant (Params' class): consumed at compile time
        read |= set(inspect.signature(kernel._variant).parameters)
    missing = [f for f in group._fields if f not in read]
    assert not missing, f"{group.__name__} fields no compiled function reads: {missing}"


def test_params_class_is_the_compiled_variant():
    P = kernel.params(model=kernel.UNICYCLE, saturate=True, rotation_gain=2.0)
    assert isinstance(P, kernel.Params) and type(P).variant == (kernel.UNICYCLE, True, True, False, False)
    assert type(P._replace(rotation_gain=0.0)).variant == (kernel.UNICYCLE, True, False, False, False)  # re-picked
    assert type(P._replace(n_ctrl=5)) is type(P)
    assert type(kernel.params(model=kernel.GENERIC, saturate=True)).variant == (kernel.GENERIC,) + (False,) * 4
    assert kernel.params(model=kernel.GENERIC).external  # a generic type's u always comes from Python
    assert type(pickle.loads(pickle.dumps(P))) is type(P)  # module attributes: numba's cache pickles them by name
    assert len(set(kernel.PARAMS_VARIANTS.values())) == len(kernel.PARAMS_VARIANTS)


def test_params_builder_is_keyword_only_and_types_every_field():
    with pytest.raises(TypeError):
        kernel.params(0)  # positional use is refused
    P = kernel.params(model=kernel.UNICYCLE, R=1, r=0, alpha=2, substeps=3.0, learn=1, vmax=None)
    hints = typing.get_type_hints(kernel.Params)
    for name in kernel.Params._fields:
        assert isinstance(getattr(P, name), hints[name]), name
    assert P.has_heading and P.vmax == np.inf and P.substeps == 3


def test_a_params_change_reaches_the_critic():
    # behaviour, not just reading: each float / bool the per-robot math reads changes u or W
    rng = np.random.default_rng(0)
    p = rng.uniform(-2, 2, (6, 2))
    goals = rng.uniform(-2, 2, (6, 2))
    W0 = rng.normal(0, 0.3, (6, 3))
    base = dict(
        model=kernel.INTEGRATOR,
        R=1.5,
        r=0.05,
        alpha=0.5,
        F=0.1,
        stabiliser=True,
        margin=0.3,
        switch_applied=True,
        learn=True,
        dt=0.01,
    )

    def step(**kw):
        st = kernel.robot_state(goals=goals, W=W0.copy(), p=p.copy())
        assert kernel.critic_step(kernel.params(**{**base, **kw}), st, kernel.counters(), kernel.workspace(6)) == 0
        return np.concatenate([st.u.ravel(), st.W.ravel()])

    ref = step()
    for kw in [
        dict(R=3.0),
        dict(r=0.2),
        dict(alpha=0.1),
        dict(F=1.0),
        dict(stabiliser=False),
        dict(margin=0.0),
        dict(switch_applied=False),
        dict(learn=False),
        dict(dt=0.02),
    ]:
        assert not np.array_equal(step(**kw), ref), kw
