"""Every shipped model compiles and steps a second with no MuJoCo warning; actuators do what u says."""

import mujoco
import numpy as np
import pytest

from mj_saferl.sim import MODELS_DIR, ROBOT_MODELS, ModelError, Sim


@pytest.mark.parametrize("scene", sorted(p.name for p in MODELS_DIR.glob("scene_*.xml")))
def test_scene_compiles_and_steps_without_warning(scene):
    m = mujoco.MjModel.from_xml_path(str(MODELS_DIR / scene))
    d = mujoco.MjData(m)
    d.ctrl[:] = 0.3
    mujoco.mj_step(m, d, int(round(1.0 / m.opt.timestep)))
    assert [w.number for w in d.warning] == [0] * len(d.warning)
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert np.all(m.opt.gravity == 0)


def test_shipped_models_are_package_data():
    names = {p.name for p in MODELS_DIR.glob("*.xml")}
    assert {"arena.xml", "integrator.xml", "unicycle.xml", "scene_integrator.xml", "scene_unicycle.xml"} <= names


@pytest.mark.parametrize("kind", ["integrator", "unicycle"])
@pytest.mark.parametrize("n", [1, 10, 37])
def test_generated_scene_any_n(kind, n):
    sim = Sim(ROBOT_MODELS[kind], n, hull_radius=0.05, timestep=0.002)
    m = sim.model
    assert len(sim.hull_geoms) == n and m.nu == n * (2 if kind == "integrator" else 3)
    # hull radius r/2, margin 0, servo time constant m/kv <= 0.01 s
    assert np.all(m.geom_size[sim.hull_geoms, 0] == 0.05)
    assert np.all(m.geom_margin[sim.hull_geoms] == 0) and np.all(m.geom_gap[sim.hull_geoms] == 0)
    for i, b in enumerate(sim.body_ids):
        for a in sim.act[i]:
            kv = m.actuator_gainprm[a, 0]
            yaw = (
                m.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT
                and m.jnt_type[m.actuator_trnid[a, 0]] == mujoco.mjtJoint.mjJNT_HINGE
            )
            inertia = m.body_inertia[b, 2] if yaw else m.body_mass[b]
            assert 0 < inertia / kv <= 0.01
    # floor takes part in no contact
    floor = m.geom("floor").id
    assert m.geom_contype[floor] == 0 and m.geom_conaffinity[floor] == 0


def test_integrator_tracks_commanded_velocity():
    sim = Sim(ROBOT_MODELS["integrator"], 2, 0.05, 0.002)
    sim.set_pose(np.array([[0.0, 0.0], [2.0, 0.0]]))
    u = np.array([[1.0, -0.5], [0.0, 2.0]])
    for _ in range(500):  # 1 s
        sim.apply(u)
        sim.step()
    np.testing.assert_allclose(sim.positions(), [[1.0, -0.5], [2.0, 2.0]], atol=0.02)  # 5 ms lag


def test_unicycle_drives_along_heading_with_small_slip():
    sim = Sim(ROBOT_MODELS["unicycle"], 1, 0.05, 0.002)
    sim.set_pose(np.array([[0.0, 0.0]]), np.array([0.5]))
    v, w = 1.0, 1.0
    slip = []
    for _ in range(1000):  # 2 s turning at 1 rad/s
        sim.apply(np.array([[v, w]]))
        sim.step()
        th = sim.headings()[0]
        qv = sim.data.qvel[sim.dadr[0, :2]]
        slip.append(abs(-np.sin(th) * qv[0] + np.cos(th) * qv[1]))
    assert sim.headings()[0] == pytest.approx(0.5 + 2.0 * w, abs=0.02)
    assert max(slip[50:]) / v < 0.01  # lateral slip below 1 % of forward speed


def test_robot_contact_means_centres_within_r():
    r = 0.1
    sim = Sim(ROBOT_MODELS["integrator"], 2, r / 2, 0.002)
    sim.set_pose(np.array([[0.0, 0.0], [r * 1.01, 0.0]]))
    sim.step()
    assert sim.robot_contacts() == 0
    sim.set_pose(np.array([[0.0, 0.0], [r * 0.99, 0.0]]))
    sim.step()
    assert sim.robot_contacts() >= 1


def test_bad_model_files(tmp_path):
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><body name='base'>")
    with pytest.raises(ModelError, match=f"model file {bad}: does not parse"):
        Sim(ROBOT_MODELS["integrator"], 2, 0.05, 0.002, robot_file=bad)
    nohull = tmp_path / "nohull.xml"
    nohull.write_text((MODELS_DIR / "integrator.xml").read_text().replace('name="hull"', 'name="shell"'))
    with pytest.raises(ModelError, match="no element named 'hull'"):
        Sim(ROBOT_MODELS["integrator"], 2, 0.05, 0.002, robot_file=nohull)
    motor = tmp_path / "motor.xml"
    motor.write_text(
        (MODELS_DIR / "integrator.xml")
        .read_text()
        .replace('<velocity name="vx" joint="x" class="integrator"/>', '<motor name="vx" joint="x"/>')
    )
    with pytest.raises(ModelError, match="actuator 'vx' is <motor>, expected <velocity>"):
        Sim(ROBOT_MODELS["integrator"], 2, 0.05, 0.002, robot_file=motor)


@pytest.mark.parametrize(
    "edit,msg",
    [
        (
            ('name="nose" class="marker"', 'name="nose" class="marker" contype="1"'),
            "geom 'nose' takes part in contacts",
        ),
        (('<geom name="hull"/>', '<geom name="hull" margin="0.02"/>'), "hull geom margin = 0.02, expected 0"),
        (('<geom name="hull"/>', '<geom name="hull" gap="0.01"/>'), "hull geom gap = 0.01, expected 0"),
        (
            ('kv="0.2"', 'kv="0.01"'),
            r"actuator 'turn' has servo time constant Izz/kv = 0.001/0.01 = 0.1 s, expected <= 0.01 s",
        ),
    ],
)
def test_custom_robot_file_checked(tmp_path, edit, msg):
    f = tmp_path / "robot.xml"
    text = (MODELS_DIR / "unicycle.xml").read_text()
    assert edit[0] in text
    f.write_text(text.replace(edit[0], edit[1]))
    with pytest.raises(ModelError, match=msg):
        Sim(ROBOT_MODELS["unicycle"], 2, 0.05, 0.002, robot_file=f)
