"""Defect 2 of issue 10: a robot file whose joint coordinates are not the hulls' world positions (or that breaks
what the audit relies on) is refused with one line before anything runs -- structurally, and by a numerical
proof on the compiled scene."""

import pytest

import mj_saferl
from mj_saferl.config import ConfigError
from mj_saferl.sim import ROBOT_MODELS, ModelError, Sim

INTEGRATOR = """<mujoco model="tiny">
  <worldbody>
    <body name="base" pos="{body_pos}"{body_attr}>
      <inertial pos="0 0 0" mass="1" diaginertia="0.001 0.001 0.001"/>
      <joint name="x" type="{x_type}" axis="{x_axis}"{x_attr}/>
      <joint name="y" type="slide" axis="{y_axis}"/>
      {extra_joint}
      <{hull_tag} name="hull" type="sphere" size="0.05" pos="{hull_pos}" contype="{ct}" conaffinity="{ct}"/>
      {child}
    </body>
  </worldbody>
  <actuator>
    <velocity name="vx" joint="{vx_joint}" kv="200"/>
    <velocity name="{vy_name}" joint="y" kv="200"/>
  </actuator>
</mujoco>"""
IDEFAULT = dict(
    body_pos="0 0 0.05",
    body_attr="",
    x_type="slide",
    x_axis="1 0 0",
    x_attr="",
    y_axis="0 1 0",
    extra_joint="",
    hull_tag="geom",
    hull_pos="0 0 0",
    ct="1",
    child="",
    vx_joint="x",
    vy_name="vy",
)

UNICYCLE = """<mujoco model="tiny-unicycle">
  <worldbody>
    <body name="base" pos="0 0 0.05"{body_attr}>
      <inertial pos="0 0 0" mass="1" diaginertia="0.001 0.001 0.001"/>
      <joint name="x" type="slide" axis="1 0 0"/>
      <joint name="y" type="slide" axis="0 1 0"/>
      <joint name="yaw" type="hinge" axis="{yaw_axis}"{yaw_attr}/>
      <geom name="hull" type="sphere" size="0.05"/>
    </body>
  </worldbody>
  <actuator>
    <velocity name="vx" joint="x" kv="200"/>
    <velocity name="vy" joint="y" kv="200"/>
    <velocity name="turn" joint="{turn_joint}" kv="0.2"/>
  </actuator>
</mujoco>"""
UDEFAULT = dict(body_attr="", yaw_axis="0 0 1", yaw_attr="", turn_joint="yaw")


def _integrator(tmp_path, **kw):
    f = tmp_path / "robot.xml"
    f.write_text(INTEGRATOR.format(**{**IDEFAULT, **kw}))
    return f


def _unicycle(tmp_path, **kw):
    f = tmp_path / "robot.xml"
    f.write_text(UNICYCLE.format(**{**UDEFAULT, **kw}))
    return f


def test_the_tiny_files_themselves_are_accepted(tmp_path):
    Sim(ROBOT_MODELS["integrator"], 3, 0.05, 0.002, robot_file=_integrator(tmp_path))
    Sim(ROBOT_MODELS["unicycle"], 3, 0.05, 0.002, robot_file=_unicycle(tmp_path))


@pytest.mark.parametrize(
    "edit,msg",
    [
        # the two files of the issue that ran with collision_free = true and hull centres 0.0707 m apart (r = 0.1)
        ({"y_axis": "1 1 0"}, r"joint 'y' moves along world axis \(0.7071, 0.7071, 0\), expected \(0, 1, 0\)"),
        ({"ct": "0"}, r"hull geom has contype = 0, conaffinity = 0, expected hulls to collide"),
        ({"x_type": "hinge", "x_axis": "0 0 1"}, r"joint 'x' is a hinge joint, expected a slide"),
        ({"vx_joint": "y"}, r"actuator 'vx' drives 'y', expected joint 'x'"),
        (
            {"child": '<body name="arm" pos="0.1 0 0"><geom name="paw" type="sphere" size="0.01"/></body>'},
            r"geom 'paw' \(in child body 'arm'\) takes part in contacts",
        ),
        ({"vy_name": "vx"}, r"actuator name 'vx' appears twice"),
        ({"hull_pos": "0.03 0 0"}, r"hull geom is offset \(0.03, 0, 0\) from the body origin"),
        ({"extra_joint": '<joint name="z" type="slide" axis="0 0 1"/>'}, r"joint 'z' adds a degree of freedom"),
        (
            {
                "child": '<body name="arm"><joint name="elbow" type="hinge"/><geom type="sphere" size="0.01" contype="0" '
                'conaffinity="0"/></body>'
            },
            r"joint 'elbow' adds a degree of freedom",
        ),
        ({"hull_tag": "site"}, r"'hull' is a <site>, expected a <geom> \(the collision hull\)"),
        (
            {"body_attr": ' euler="0 0 0.5"'},
            r"joint 'x' moves along world axis \(0.8776, 0.4794, 0\), expected \(1, 0, 0\)",
        ),
        # structurally fine, but the joint coordinates are not world positions: only the numerical proof sees it
        (
            {"body_pos": "0.2 0 0.05"},
            r"robot \d+'s hull is at world \(.*\) for joint coordinates \(.*\), expected the same",
        ),
        ({"x_attr": ' ref="0.3"'}, r"robot \d+'s hull is at world .* expected the same"),
    ],
)
def test_integrator_file_refused(tmp_path, edit, msg):
    f = _integrator(tmp_path, **edit)
    with pytest.raises(ModelError, match=msg) as exc:
        Sim(ROBOT_MODELS["integrator"], 3, 0.05, 0.002, robot_file=f)
    assert "\n" not in str(exc.value) and str(f) in str(exc.value)


def test_joint_name_of_another_element_is_refused(tmp_path):
    f = _integrator(tmp_path, child='<site name="x2"/>')
    f.write_text(
        f.read_text()
        .replace('<joint name="x"', '<joint name="q"')
        .replace(
            '<geom name="hull"',
            '<geom name="x" type="sphere" size="0.01" contype="0" conaffinity="0"/><geom name="hull"',
        )
    )
    with pytest.raises(ModelError, match=r"'x' is a <geom>, expected a <joint>"):
        Sim(ROBOT_MODELS["integrator"], 2, 0.05, 0.002, robot_file=f)


def test_extra_actuator_is_refused(tmp_path):
    f = _integrator(tmp_path)
    f.write_text(f.read_text().replace("</actuator>", '<velocity name="boost" joint="x" kv="50"/></actuator>'))
    with pytest.raises(ModelError, match=r"actuator 'boost' is not one of \['vx', 'vy'\]"):
        Sim(ROBOT_MODELS["integrator"], 2, 0.05, 0.002, robot_file=f)


@pytest.mark.parametrize(
    "edit,msg",
    [
        ({"yaw_axis": "0 0 -1"}, r"joint 'yaw' moves along world axis \(0, 0, -1\), expected \(0, 0, 1\)"),
        ({"yaw_axis": "0 1 0"}, r"joint 'yaw' moves along world axis"),
        ({"turn_joint": "x"}, r"actuator 'turn' drives 'x', expected joint 'yaw'"),
        ({"body_attr": ' euler="0 0 0.7"'}, r"joint 'x' moves along world axis"),
        # the heading hinge is not the world yaw: only the numerical proof sees it
        (
            {"yaw_attr": ' ref="0.5"'},
            r"robot \d+'s body has world yaw .* for heading joint .*, expected the heading to be "
            r"the world yaw",
        ),
    ],
)
def test_unicycle_file_refused(tmp_path, edit, msg):
    with pytest.raises(ModelError, match=msg):
        Sim(ROBOT_MODELS["unicycle"], 3, 0.05, 0.002, robot_file=_unicycle(tmp_path, **edit))


def test_episode_with_skewed_axis_refused_before_simulating(tmp_path):
    """The issue's false collision_free: refused up front, no run directory."""
    f = _integrator(tmp_path, y_axis="1 1 0")
    # the guard's check (on by default) loads the file at resolve: the error names the field
    with pytest.raises(ConfigError, match=r"robot_file: got '.*': .*joint 'y' moves along world axis"):
        mj_saferl.run_episode(mj_saferl.resolve(robots=2, duration=0.5, robot_file=str(f)), out=tmp_path / "run")
    cfg = mj_saferl.resolve(robots=2, duration=0.5, robot_file=str(f), method="critic")  # no guard: at the episode
    with pytest.raises(ModelError, match="joint 'y' moves along world axis"):
        mj_saferl.run_episode(cfg, out=tmp_path / "run")
    assert not (tmp_path / "run").exists() and not list(tmp_path.glob(".run.incomplete-*"))
