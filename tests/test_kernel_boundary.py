"""The kernel's typed boundary: every field of every group reaches the compiled code, and the builders
give one compiled signature whatever Python types the Config holds."""

import ast
import inspect
import typing

import numpy as np
import pytest

from mj_saferl.core import kernel

GROUPS = [kernel.Params, kernel.MjViews, kernel.RobotState, kernel.Counters, kernel.Logs]


def _attributes_read_in_jitted_functions() -> set[str]:
    tree = ast.parse(inspect.getsource(kernel))
    read = set()
    for node in tree.body:
        if isinstance(node, ast.FunctionDef) and any("njit" in ast.unparse(d) for d in node.decorator_list):
            for sub in ast.walk(node):
                if isinstance(sub, ast.Attribute) and isinstance(sub.value, ast.Name):
                    read.add(sub.attr)
    return read


@pytest.mark.parametrize("group", GROUPS, ids=lambda g: g.__name__)
def test_every_field_is_read_by_the_kernel(group):
    read = _attributes_read_in_jitted_functions()
    if group is kernel.Counters:  # unpacked as a whole: ist, fst = C.ints, C.floats
        assert {"ints", "floats"} <= read
        return
    missing = [f for f in group._fields if f not in read]
    assert not missing, f"{group.__name__} fields no compiled function reads: {missing}"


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
