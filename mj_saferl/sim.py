"""The one module that touches MuJoCo: build the scene for N robots, read states, write controls,
step, count contacts, read warnings.

Scenes are generated from the shipped robot file (one robot) and the shared arena file: the robot's
body and actuators are copied N times with the prefix ``robot{i}_`` (``robot3_base``,
``robot3_vx``, ...). Everything is looked up by name.
"""

from __future__ import annotations

import copy
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from .robots import MODELS_DIR, ROBOTS, RobotType
from .robots.registry import MAX_SERVO_LAG, ROBOT_PREFIX, robot_name


@dataclass(frozen=True)
class RobotModel:
    """How a robot MJCF file maps to the paper's (z, u) (the fields of a :class:`mj_saferl.robots.RobotType`
    the scene builder reads; a RobotType can be passed wherever a RobotModel is).

    joints: (x slide, y slide[, yaw hinge]); actuators: the velocity servos, in order: x, y (world frame)[, yaw];
    drive: "direct" (u = the servo targets) or "unicycle" (u = (v, omega) -> (v cos th, v sin th, omega)).
    """

    name: str
    file: str
    joints: tuple[str, ...]
    actuators: tuple[str, ...]
    drive: str = "direct"
    body: str = "base"
    hull: str = "hull"


ROBOT_MODELS = ROBOTS  # the robot-type registry (mj_saferl.robots): name -> RobotType
START_KEY = "start"  # model.xml's keyframe of the episode's start state
CONTACT_SENSOR = "robot_contacts"  # <contact data="found">: every contact of the scene (only hulls collide)
OBSTACLE_BODY = "obstacles"  # the static body holding every obstacle geom
OBSTACLE_SENSOR = "obstacle_contacts"  # <contact body1="obstacles">: robot-obstacle contacts
OBSTACLE_HALF_HEIGHT = 0.25  # m: obstacles are extruded prisms around the hulls' plane

_DIVERGED = ("BADQACC", "BADQVEL", "BADQPOS", "BADCTRL")  # the warnings of an unstable simulation
_WARNING_NAMES = ("INERTIA", "CONTACTFULL", "CNSTRFULL", "BADQPOS", "BADQVEL", "BADQACC", "BADCTRL")
_REF_ATTRS = ("joint", "site", "body", "tendon", "target", "refsite", "jointinparent")


class ModelError(ValueError):
    """A robot or arena MJCF file that cannot be used."""


def _parse(path: Path) -> ET.Element:
    try:
        return ET.parse(path).getroot()
    except (ET.ParseError, OSError, ValueError) as exc:  # (ValueError: e.g. a NUL in the path)
        raise ModelError(f"model file {path}: does not parse as MJCF ({exc})") from None


def _add_obstacles(world: ET.Element, sensor: ET.Element, obstacles, z: float) -> None:
    """Each obstacle as colliding geoms (margin 0) of one static body, extruded vertically around the
    hulls' plane z: a disc is a cylinder, a box a box, a segment wall a box with a cylinder at each end
    (exactly the planar capsule the controller and the audit measure). A second contact sensor counts
    the robot-obstacle contacts."""
    import math

    if not obstacles:
        return
    body = ET.SubElement(world, "body", name=OBSTACLE_BODY, pos=f"0 0 {z:.17g}")
    H = OBSTACLE_HALF_HEIGHT
    common = dict(contype="1", conaffinity="1", margin="0", gap="0", condim="1", rgba="0.45 0.45 0.5 1")
    for k, o in enumerate(obstacles):
        if o.kind == "disc":
            ET.SubElement(
                body,
                "geom",
                name=f"obstacle{k}",
                type="cylinder",
                size=f"{o.radius:.17g} {H}",
                pos=f"{o.centre[0]:.17g} {o.centre[1]:.17g} 0",
                **common,
            )
        elif o.kind == "box":
            ET.SubElement(
                body,
                "geom",
                name=f"obstacle{k}",
                type="box",
                size=f"{o.half_sizes[0]:.17g} {o.half_sizes[1]:.17g} {H}",
                pos=f"{o.centre[0]:.17g} {o.centre[1]:.17g} 0",
                euler=f"0 0 {o.yaw:.17g}",
                **common,
            )
        else:
            (ax, ay), (bx, by), t = o.a, o.b, o.thickness / 2
            L = math.hypot(bx - ax, by - ay)
            ET.SubElement(
                body,
                "geom",
                name=f"obstacle{k}",
                type="box",
                size=f"{L / 2:.17g} {t:.17g} {H}",
                pos=f"{(ax + bx) / 2:.17g} {(ay + by) / 2:.17g} 0",
                euler=f"0 0 {math.atan2(by - ay, bx - ax):.17g}",
                **common,
            )
            for e, (x, y) in enumerate(((ax, ay), (bx, by))):
                ET.SubElement(
                    body,
                    "geom",
                    name=f"obstacle{k}_end{e}",
                    type="cylinder",
                    size=f"{t:.17g} {H}",
                    pos=f"{x:.17g} {y:.17g} 0",
                    **common,
                )
    ET.SubElement(sensor, "contact", name=OBSTACLE_SENSOR, body1=OBSTACLE_BODY, data="found", num="1")


def build_scene_xml(
    robot: RobotModel | RobotType,
    n: int,
    hull_radius: float,
    timestep: float,
    half_extent: float,
    robot_file: Path | None = None,
    arena_file: Path | None = None,
    ctrl_limits=None,
    starts=None,
    goals=None,
    colors=None,
    obstacles=(),
) -> str:
    """MJCF text of the arena with n copies of the robot. half_extent: floor half-size, metres.

    ctrl_limits: per actuator, a bound b (or None) written as ctrlrange [-b, b]: the robot's own speed /
    turn-rate limit, enforced by MuJoCo.

    The episode, when given: starts (n, 2) m become each robot's model position with the slide joints' ``ref``
    at the same values, so qpos stays the world position and the model's reference configuration qpos0 — what
    MuJoCo's viewer and mj_resetData load — has every robot at its start (headings: the keyframe ``start``
    written by :meth:`Sim.save_xml`; a rotated body would turn its slide axes); goals (n, 2)
    become visual sites ``robot{i}_goal`` (no contacts: sites never collide); colors (n, 3|4) RGB(A) in
    [0, 1] colour each robot's hull (the video's and figures' :func:`mj_saferl.viz.render.robot_colors`);
    obstacles: mj_saferl.core.obstacles.Obstacle's, as static geoms."""
    robot_path = Path(robot_file) if robot_file else MODELS_DIR / robot.file
    arena_path = Path(arena_file) if arena_file else MODELS_DIR / "arena.xml"
    rroot, aroot = _parse(robot_path), _parse(arena_path)
    bodies = [b for b in rroot.iter("body") if b.get("name") == robot.body]
    if not bodies:
        raise ModelError(f"model file {robot_path}: no body named {robot.body!r}")
    body = bodies[0]
    names = {e.get("name") for e in body.iter() if e.get("name")}
    for part in robot.joints + (robot.hull,):
        if part not in names:
            raise ModelError(f"model file {robot_path}: body {robot.body!r} has no element named {part!r}")
    _check_robot_xml(rroot, body, robot, robot_path)
    acts = {a.get("name"): a for a in (rroot.find("actuator") or [])}
    for a in robot.actuators:
        if a not in acts:
            raise ModelError(f"model file {robot_path}: no actuator named {a!r}")
        if acts[a].tag != "velocity":
            raise ModelError(f"model file {robot_path}: actuator {a!r} is <{acts[a].tag}>, expected <velocity>")
        if acts[a].get("joint") is None:
            raise ModelError(
                f"model file {robot_path}: actuator {a!r} has no joint transmission, expected "
                "joint=\"...\" (site transmissions make MuJoCo's step O(N^2))"
            )
    for name, bound in zip(robot.actuators, ctrl_limits or ()):
        if bound is not None:
            acts[name].set("ctrllimited", "true")
            acts[name].set("ctrlrange", f"{-bound:.17g} {bound:.17g}")
    hull = next(e for e in body.iter("geom") if e.get("name") == robot.hull)
    hull.set("size", f"{hull_radius:.17g}")

    # merge the robot's defaults, then n bodies and their actuators
    adef = aroot.find("default")
    if adef is None:
        adef = ET.SubElement(aroot, "default")
    for d in rroot.findall("default"):
        adef.extend(list(d))
    opt = aroot.find("option")
    if opt is None:
        opt = ET.Element("option")
        aroot.insert(0, opt)
    opt.set("timestep", f"{timestep:.17g}")
    # MuJoCo's default arena grows with nv^2 (4.5 GiB for 10,000 robots); what a step needs is the
    # broad phase (~2 bytes per geom pair, at most half of the arena) plus room for contacts: size it with n
    size = aroot.find("size")
    if size is None:
        size = ET.Element("size")
        aroot.insert(0, size)
    if size.get("memory") is None:
        size.set("memory", f"{64 + (5 * (n + 2) ** 2) // 2**20}M")
    world = aroot.find("worldbody")
    floor = next((g for g in world.iter("geom") if g.get("name") == "floor"), None)
    if floor is not None:
        floor.set("size", f"{half_extent:.6g} {half_extent:.6g} 0.1")
    for cam in world.iter("camera"):
        if cam.get("name") == "top":
            cam.set("fovy", f"{min(2.0 * half_extent, 179.0):.6g}")  # MuJoCo caps fovy; the renderer sets its own
    actuator = aroot.find("actuator")
    if actuator is None:
        actuator = ET.SubElement(aroot, "actuator")
    # one robot (body + actuators) serialised once with a placeholder prefix, then repeated as text
    pre = "\x00ROBOT\x00"
    PX, PY, RGBA = "\x00PX\x00", "\x00PY\x00", "\x00RGBA\x00"
    b = copy.deepcopy(body)
    for e in b.iter():
        if e.get("name"):
            e.set("name", pre + e.get("name"))
    joints = {e.get("name"): e for e in b.iter("joint")}
    if starts is not None:
        z = (b.get("pos") or "0 0 0").split()[2]
        b.set("pos", f"{PX} {PY} {z}")
        joints[pre + robot.joints[0]].set("ref", PX)
        joints[pre + robot.joints[1]].set("ref", PY)
    if colors is not None:
        next(e for e in b.iter("geom") if e.get("name") == pre + robot.hull).set("rgba", RGBA)
    body_xml = ET.tostring(b, encoding="unicode")
    act_xml = []
    for a in acts.values():
        a2 = copy.deepcopy(a)
        a2.set("name", pre + a2.get("name"))
        for k in _REF_ATTRS:
            if a2.get(k):
                a2.set(k, pre + a2.get(k))
        act_xml.append(ET.tostring(a2, encoding="unicode"))
    act_xml = "".join(act_xml)
    sensor = aroot.find("sensor")
    if sensor is None:
        sensor = ET.SubElement(aroot, "sensor")
    ET.SubElement(sensor, "contact", name=CONTACT_SENSOR, data="found", num="1")
    pos = (body.get("pos") or "0 0 0").split()
    _add_obstacles(world, sensor, obstacles, float(pos[2]) if len(pos) == 3 else 0.0)  # at the hulls' height
    ET.SubElement(world, "robots_here")
    ET.SubElement(actuator, "actuators_here")
    text = ET.tostring(aroot, encoding="unicode")

    def one(i):
        x = body_xml.replace(pre, ROBOT_PREFIX.format(i))
        if starts is not None:
            x = x.replace(PX, f"{starts[i][0]:.17g}").replace(PY, f"{starts[i][1]:.17g}")
        if colors is not None:
            c = list(colors[i]) + [1.0] * (4 - len(colors[i]))
            x = x.replace(RGBA, " ".join(f"{v:.4g}" for v in c))
        return x

    bodies = "".join(one(i) for i in range(n))
    if goals is not None:
        gs = hull_radius
        bodies += "".join(
            f'<site name="{ROBOT_PREFIX.format(i)}goal" type="cylinder" size="{gs:.6g} 0.001" '
            f'pos="{g[0]:.17g} {g[1]:.17g} 0.001" '
            f'rgba="{" ".join(f"{v:.4g}" for v in (list(colors[i][:3]) if colors is not None else [0.2, 0.4, 0.9]))}'
            f' 0.5"'
            f' group="2"/>'
            for i, g in enumerate(goals)
        )
    actuators = "".join(act_xml.replace(pre, ROBOT_PREFIX.format(i)) for i in range(n))
    return text.replace("<robots_here />", bodies).replace("<actuators_here />", actuators)


_MODELS: dict = {}  # this process's compiled scenes by shape (_reuse_key), for Sim(..., reuse=True)
_MODELS_MAX = 4


def _reuse_key(
    robot, n, hull_radius, timestep, half_extent, robot_file, arena_file, ctrl_limits, starts, goals, colors, obstacles
):
    """What a compiled scene depends on besides the episode's starts, goals and floor size, or None when it is not
    reused: static obstacles (scenario draws may move them) and robot files given as paths (they may change)."""
    if obstacles or robot_file is not None or arena_file is not None:
        return None
    c = None if colors is None else np.asarray(colors, dtype=float).tobytes()
    lim = None if ctrl_limits is None else tuple(None if b is None else float(b) for b in ctrl_limits)
    return (repr(robot), int(n), float(hull_radius), float(timestep), lim, c, starts is None, goals is None)


class Sim:
    """A MuJoCo world of n robots of one RobotModel.

    positions (N, 2) metres, headings (N,) radians (unicycle), ctrl commands u (N, m).
    MuJoCo's silent reset of a diverged state is disabled: divergence shows in ``warnings()``.
    """

    def __init__(
        self,
        robot: RobotModel | RobotType,
        n: int,
        hull_radius: float,
        timestep: float,
        half_extent: float = 8.0,
        robot_file: Path | None = None,
        arena_file: Path | None = None,
        ctrl_limits=None,
        starts=None,
        goals=None,
        colors=None,
        obstacles=(),
        reuse: bool = False,
    ):
        """starts, goals, colors: the episode written into the scene (see :func:`build_scene_xml`);
        obstacles: its static obstacles. reuse: take the compiled MjModel of an earlier Sim of this process with
        the same shape (see :func:`_reuse_key`) and write this episode's starts, goals and floor into it
        (:meth:`_adopt`): the same model, field for field, as compiling the scene anew (a test compares them)."""
        self.robot, self.n = robot, n
        self._xml_args = (
            robot,
            n,
            hull_radius,
            timestep,
            half_extent,
            robot_file,
            arena_file,
            ctrl_limits,
            starts,
            goals,
            colors,
            obstacles,
        )
        self._xml = None
        self.start_qpos = None
        key = _reuse_key(*self._xml_args) if reuse else None
        if key is not None and key in _MODELS:
            self._adopt(_MODELS[key], starts, goals, half_extent)
            return
        try:
            self.model = mujoco.MjModel.from_xml_string(self.xml)
        except ValueError as exc:
            raise ModelError(f"model for {n} {robot.name} robots does not compile: {exc}") from None
        self.model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_AUTORESET
        self.data = mujoco.MjData(self.model)
        m = self.model
        jid = np.array([[m.joint(robot_name(i, j)).id for j in robot.joints] for i in range(n)])
        self.qadr = m.jnt_qposadr[jid]  # (N, k)
        self.dadr = m.jnt_dofadr[jid]
        self.act = np.array([[m.actuator(robot_name(i, a)).id for a in robot.actuators] for i in range(n)])
        self.contact_adr = int(m.sensor_adr[m.sensor(CONTACT_SENSOR).id])
        # robot-obstacle contacts (-1: no obstacles); robot-robot contacts are the rest
        self.obstacle_contact_adr = int(m.sensor_adr[m.sensor(OBSTACLE_SENSOR).id]) if obstacles else -1
        self.hull_geoms = np.array([m.geom(robot_name(i, robot.hull)).id for i in range(n)])
        self.body_ids = np.array([m.body(robot_name(i, robot.body)).id for i in range(n)])
        self.has_heading = len(robot.joints) == 3
        check_world_frame(self, robot_file or MODELS_DIR / robot.file)
        self._check_robot(robot_file or MODELS_DIR / robot.file)
        self._views()
        self.goal_sites = np.array([m.site(robot_name(i, "goal")).id for i in range(n)]) if goals is not None else None
        self._floor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor")
        self._top = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, "top")
        # what an episode writes into the model (robots leaving the scene stop colliding): restored on reuse
        self._contype0, self._conaffinity0 = m.geom_contype.copy(), m.geom_conaffinity.copy()
        if key is not None:
            if len(_MODELS) >= _MODELS_MAX:
                _MODELS.pop(next(iter(_MODELS)))
            _MODELS[key] = self

    def _views(self) -> None:
        """Array views into qpos / qvel when the robots' joints are laid out regularly (the generated scenes)."""
        self._qpos_xy = self._view(self.data.qpos, self.qadr[:, :2])
        self._qvel_xy = self._view(self.data.qvel, self.dadr[:, :2])
        self._qpos_yaw = self._view(self.data.qpos, self.qadr[:, 2:3]) if self.has_heading else None
        if self._qpos_yaw is not None:
            self._qpos_yaw = self._qpos_yaw[:, 0]

    @property
    def xml(self) -> str:
        """The MJCF text of this episode's scene (generated on first use when the model was reused)."""
        if self._xml is None:
            self._xml = build_scene_xml(*self._xml_args)
        return self._xml

    def _adopt(self, other: "Sim", starts, goals, half_extent: float) -> None:
        """Share other's compiled model (same shape, checked when it was built), with this episode written into
        it as the XML would: bodies and slide references (qpos0) at the starts, goal sites, floor and top
        camera sized to the scene; then MuJoCo's qpos0-derived constants (mj_setConst) and fresh MjData."""
        names = (
            "model",
            "qadr",
            "dadr",
            "act",
            "contact_adr",
            "obstacle_contact_adr",
            "hull_geoms",
            "body_ids",
            "has_heading",
            "goal_sites",
            "_floor",
            "_top",
            "_contype0",
            "_conaffinity0",
        )
        for k in names:
            setattr(self, k, getattr(other, k))
        m = self.model
        m.geom_contype[:], m.geom_conaffinity[:] = self._contype0, self._conaffinity0
        if starts is not None:
            st = np.asarray(starts, dtype=float)
            m.body_pos[self.body_ids, 0], m.body_pos[self.body_ids, 1] = st[:, 0], st[:, 1]
            m.qpos0[self.qadr[:, 0]], m.qpos0[self.qadr[:, 1]] = st[:, 0], st[:, 1]
        if goals is not None:
            g = np.asarray(goals, dtype=float)
            m.site_pos[self.goal_sites, 0], m.site_pos[self.goal_sites, 1] = g[:, 0], g[:, 1]
        # the XML's numbers as written there (floor and fovy to 6 digits)
        if self._floor >= 0:
            m.geom_size[self._floor, :2] = float(f"{half_extent:.6g}")
        if self._top >= 0:
            m.cam_fovy[self._top] = float(f"{min(2.0 * half_extent, 179.0):.6g}")
        self.data = mujoco.MjData(m)
        mujoco.mj_setConst(m, self.data)
        self._views()

    def _check_robot(self, path) -> None:
        """What the safety bookkeeping relies on, read off the compiled robot 0: only the hull collides,
        with margin and gap 0; every servo's time constant (inertia / kv) is at most MAX_SERVO_LAG."""
        m, b = self.model, self.body_ids[0]
        for g in np.flatnonzero(m.geom_bodyid == b):
            name = m.geom(g).name.removeprefix(ROBOT_PREFIX.format(0))
            if g == self.hull_geoms[0]:
                for attr in ("margin", "gap"):
                    v = float(getattr(m, f"geom_{attr}")[g])
                    if v != 0:
                        raise ModelError(
                            f"model file {path}: hull geom {attr} = {v:g}, expected 0 "
                            "(a contact must mean centres within r)"
                        )
            elif m.geom_contype[g] or m.geom_conaffinity[g]:
                raise ModelError(
                    f"model file {path}: geom {name!r} takes part in contacts, expected only the hull "
                    "(radius r/2) to collide; set contype=\"0\" conaffinity=\"0\""
                )
        for a in self.act[0]:
            kv = float(m.actuator_gainprm[a, 0])
            hinge = (
                m.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT
                and m.jnt_type[m.actuator_trnid[a, 0]] == mujoco.mjtJoint.mjJNT_HINGE
            )
            inertia = float(m.body_inertia[b, 2] if hinge else m.body_mass[b])
            lag = inertia / kv if kv > 0 else float("inf")
            if not lag <= MAX_SERVO_LAG:
                act = m.actuator(a).name.removeprefix(ROBOT_PREFIX.format(0))
                raise ModelError(
                    f"model file {path}: actuator {act!r} has servo "
                    f"time constant {'Izz' if hinge else 'm'}/kv = {inertia:g}/{kv:g} = {lag:.4g} s, "
                    f"expected <= {MAX_SERVO_LAG:g} s"
                )

    @staticmethod
    def _view(buf: np.ndarray, adr: np.ndarray):
        """A strided (N, k) view of buf at addresses adr (N, k) if they are regular, else the index array."""
        n, k = adr.shape
        if n == 0:
            return adr
        stride = int(adr[1, 0] - adr[0, 0]) if n > 1 else k
        start = int(adr[0, 0])
        expect = start + stride * np.arange(n)[:, None] + np.arange(k)[None, :]
        if stride < k or not np.array_equal(adr, expect) or start + stride * (n - 1) + k > len(buf):
            return adr
        return np.lib.stride_tricks.as_strided(buf[start:], shape=(n, k), strides=(stride * buf.itemsize, buf.itemsize))

    # -- state -------------------------------------------------------------------------------
    def _read(self, view, adr, buf):
        return view.copy() if view is not adr else buf[adr]

    def positions(self) -> np.ndarray:
        """(N, 2) metres, a copy."""
        return self._read(self._qpos_xy, self.qadr[:, :2], self.data.qpos)

    def headings(self) -> np.ndarray | None:
        """(N,) radians, a copy (None without a yaw joint)."""
        return self._read(self._qpos_yaw, self.qadr[:, 2], self.data.qpos) if self.has_heading else None

    def set_pose(self, positions: np.ndarray, headings: np.ndarray | None = None) -> None:
        self.data.qpos[self.qadr[:, 0]] = positions[:, 0]
        self.data.qpos[self.qadr[:, 1]] = positions[:, 1]
        if self.has_heading:
            self.data.qpos[self.qadr[:, 2]] = 0.0 if headings is None else headings
        self.data.qvel[:] = 0.0
        mujoco.mj_forward(self.model, self.data)
        if self.start_qpos is None:
            self.start_qpos = self.data.qpos.copy()  # the episode's start: model.xml's keyframe "start"

    def velocities(self) -> np.ndarray:
        """World-frame planar velocities (N, 2) m/s."""
        return self._read(self._qvel_xy, self.dadr[:, :2], self.data.qvel)

    def servo_lag(self) -> float:
        """Time constant m / kv (s) of the translational velocity servos (robot 0)."""
        return float(self.model.body_mass[self.body_ids[0]] / self.model.actuator_gainprm[self.act[0, 0], 0])

    def diverged(self) -> str | None:
        """Name of a MuJoCo instability warning raised so far (non-finite or huge qpos/qvel/qacc/ctrl), or None."""
        counts = self.data.warning.number
        for name in _DIVERGED:
            if counts[int(getattr(mujoco.mjtWarning, "mjWARN_" + name))]:
                return name
        return None

    def time(self) -> float:
        return float(self.data.time)

    # -- actuation ---------------------------------------------------------------------------
    def apply(self, u: np.ndarray) -> None:
        """Write u (N, m) to the servos (unicycle: (v, omega) at the current heading)."""
        from .core.kernel import write_ctrl

        th = self.headings() if self.has_heading else np.zeros(self.n)
        cs = np.column_stack((np.cos(th), np.sin(th)))
        write_ctrl(self.data.ctrl, self.act, np.ascontiguousarray(u, dtype=float), cs, self.robot.drive == "unicycle")

    def step(self, nsteps: int = 1) -> None:
        mujoco.mj_step(self.model, self.data, nsteps)

    def deactivate(self, robots: np.ndarray) -> None:
        """Remove robots from the scene: no more contacts, commands 0 (they stop where they are)."""
        g = self.hull_geoms[robots]
        self.model.geom_contype[g] = 0
        self.model.geom_conaffinity[g] = 0
        self.data.ctrl[self.act[robots]] = 0.0

    # -- ground truth ------------------------------------------------------------------------
    def robot_contacts(self) -> int:
        """MuJoCo's contacts found in the last step (only robot hulls collide, margin 0: touching or
        overlapping hulls), read from the scene's contact sensor."""
        return int(self.data.sensordata[self.contact_adr])

    def kernel_arrays(self) -> dict:
        """What mj_saferl.kernel.run reads and writes: addresses, views and index arrays."""
        m, d = self.model, self.data
        qth = self.qadr[:, 2] if self.has_heading else np.zeros(self.n, dtype=np.int64)
        bad = np.array([int(getattr(mujoco.mjtWarning, "mjWARN_" + w)) for w in _DIVERGED], dtype=np.int64)
        return dict(
            m_addr=m._address,
            d_addr=d._address,
            qpos=d.qpos,
            qvel=d.qvel,
            ctrl=d.ctrl,
            sensordata=d.sensordata,
            contact_adr=self.contact_adr,
            obstacle_contact_adr=self.obstacle_contact_adr,
            warnings=d.warning.number,
            bad_warnings=bad,
            qx=np.ascontiguousarray(self.qadr[:, 0], dtype=np.int64),
            qy=np.ascontiguousarray(self.qadr[:, 1], dtype=np.int64),
            qth=np.ascontiguousarray(qth, dtype=np.int64),
            dx=np.ascontiguousarray(self.dadr[:, 0], dtype=np.int64),
            dy=np.ascontiguousarray(self.dadr[:, 1], dtype=np.int64),
            act=np.ascontiguousarray(self.act, dtype=np.int64),
            hull_geom=self.hull_geoms.astype(np.int64),
            geom_contype=m.geom_contype,
            geom_conaffinity=m.geom_conaffinity,
        )

    def warnings(self) -> dict[str, int]:
        out = {}
        for name in _WARNING_NAMES:
            out[name] = int(self.data.warning[int(getattr(mujoco.mjtWarning, "mjWARN_" + name))].number)
        return out

    def save_xml(self, path: Path) -> None:
        """The exact scene that ran, reopenable in MuJoCo's viewer, with the start state as keyframe ``start``
        (``mj_resetDataKeyframe(m, d, m.key("start").id)``)."""
        if self.start_qpos is None:
            mujoco.mj_saveLastXML(str(path), self.model)
            return
        # the generated text itself (numbers to 17 digits; MuJoCo's own writers round to 6) plus the keyframe
        qpos = " ".join(f"{v:.17g}" for v in self.start_qpos)
        key = f'<keyframe><key name="{START_KEY}" time="0" qpos="{qpos}"/></keyframe>'
        head, sep, tail = self.xml.rpartition("</mujoco>")
        Path(path).write_text(head + key + "\n" + sep + tail)


# -- robot files whose joint coordinates are not world positions (issue 10, defect 2) ---------------
# The kernel, the audit and the controllers read (x, y[, yaw]) straight from qpos. That is the hull's world
# position (and heading) only if the joints are world-aligned slides (and a vertical hinge) on a body with no
# offset; the checks below refuse every other file, first by structure (a clear message), then numerically.

_FRAME_TRIALS = 3  # random qpos draws of the numerical proof
_FRAME_TOL = 1e-9  # m (and rad), relative to the coordinates' size


def _check_robot_xml(rroot: ET.Element, body: ET.Element, robot: RobotModel, path: Path) -> None:
    """What the MJCF text must satisfy before it is copied N times: the hull is a <geom> of the robot body
    itself (not a site, not in a child body); actuator names are unique and present."""
    for part, tag in [(j, "joint") for j in robot.joints] + [(robot.hull, "geom")]:
        found = [e for e in body.iter() if e.get("name") == part]
        if not any(e.tag == tag for e in found):
            what = "the collision hull" if tag == "geom" else "a joint of the robot body"
            raise ModelError(f"model file {path}: {part!r} is a <{found[0].tag}>, expected a <{tag}> ({what})")
    if not any(e.get("name") == robot.hull for e in body.findall("geom")):
        raise ModelError(
            f"model file {path}: hull geom {robot.hull!r} is in a child body of {robot.body!r}, "
            f"expected it directly in body {robot.body!r}"
        )
    seen: set[str] = set()
    for a in rroot.iter("actuator"):
        for e in a:
            name = e.get("name")
            if name is None:
                raise ModelError(f"model file {path}: an actuator <{e.tag}> has no name, expected every actuator named")
            if name in seen:
                raise ModelError(f"model file {path}: actuator name {name!r} appears twice, expected unique names")
            seen.add(name)
    extra = sorted(seen - set(robot.actuators))
    if extra:
        raise ModelError(
            f"model file {path}: actuator {extra[0]!r} is not one of {list(robot.actuators)}, "
            "expected only the robot's velocity servos"
        )


def _subtree(m, root: int) -> np.ndarray:
    """Body ids of the subtree rooted at body ``root`` (itself included)."""
    inside = np.zeros(m.nbody, dtype=bool)
    inside[root] = True
    for b in range(root + 1, m.nbody):  # MuJoCo orders bodies depth-first: a parent before its children
        inside[b] = inside[m.body_parentid[b]]
    return np.flatnonzero(inside)


def _vec(v) -> str:
    return "(" + ", ".join(f"{x:.4g}" for x in v) + ")"


def check_world_frame(sim: "Sim", path) -> None:
    """Refuse a robot file for which the joint coordinates the kernel reads are not the hull's world
    position (x, y) and, for unicycles, the body's world yaw. Structure first (one clear reason), then a
    numerical proof on every robot: for random qpos, ``mj_kinematics`` must put each hull's centre at the
    (x, y) read from qpos, and the heading hinge must be the body's world yaw with the z axis vertical."""
    m, d, robot = sim.model, sim.data, sim.robot
    b0, pre = int(sim.body_ids[0]), ROBOT_PREFIX.format(0)
    want_type = [mujoco.mjtJoint.mjJNT_SLIDE, mujoco.mjtJoint.mjJNT_SLIDE, mujoco.mjtJoint.mjJNT_HINGE]
    kinds = {
        int(k): v
        for k, v in {
            mujoco.mjtJoint.mjJNT_SLIDE: "slide",
            mujoco.mjtJoint.mjJNT_HINGE: "hinge",
            mujoco.mjtJoint.mjJNT_BALL: "ball",
            mujoco.mjtJoint.mjJNT_FREE: "free",
        }.items()
    }
    jids = [m.joint(pre + j).id for j in robot.joints]
    # degrees of freedom: exactly the listed joints, in the robot's subtree, none elsewhere
    bodies = _subtree(m, b0)
    own = [j for j in range(m.njnt) if m.jnt_bodyid[j] in bodies]
    extra = [m.joint(j).name.removeprefix(pre) for j in own if j not in jids]
    if extra:
        raise ModelError(
            f"model file {path}: joint {extra[0]!r} adds a degree of freedom, expected only the joints "
            f"{list(robot.joints)}"
        )
    for name, j, t in zip(robot.joints, jids, want_type):
        if int(m.jnt_type[j]) != int(t):
            raise ModelError(
                f"model file {path}: joint {name!r} is a {kinds.get(int(m.jnt_type[j]), '?')} joint, "
                f"expected a {kinds[int(t)]}"
            )
        if m.jnt_bodyid[j] != b0:
            raise ModelError(
                f"model file {path}: joint {name!r} is in a child body, expected it in body {robot.body!r}"
            )
    # actuators: the i-th drives the i-th joint
    for name, a, j, jname in zip(robot.actuators, sim.act[0], jids, robot.joints):
        if int(m.actuator_trntype[a]) != int(mujoco.mjtTrn.mjTRN_JOINT) or m.actuator_trnid[a, 0] != j:
            got = (
                m.joint(int(m.actuator_trnid[a, 0])).name.removeprefix(pre)
                if m.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT
                else "no joint"
            )
            raise ModelError(f"model file {path}: actuator {name!r} drives {got!r}, expected joint {jname!r}")
        if not np.allclose(m.actuator_gear[a], [1, 0, 0, 0, 0, 0]):
            raise ModelError(
                f"model file {path}: actuator {name!r} has gear {_vec(m.actuator_gear[a])}, expected "
                "(1, 0, 0, 0, 0, 0) (the command is the joint velocity)"
            )
    # the hull: a sphere or a cylinder at the body origin that collides with the other hulls
    h = int(sim.hull_geoms[0])
    if int(m.geom_type[h]) not in (int(mujoco.mjtGeom.mjGEOM_SPHERE), int(mujoco.mjtGeom.mjGEOM_CYLINDER)):
        raise ModelError(
            f"model file {path}: hull geom type is {mujoco.mjtGeom(m.geom_type[h]).name}, expected a "
            "sphere or cylinder (contact must mean centres within r)"
        )
    if not (m.geom_contype[h] & m.geom_conaffinity[h]):
        raise ModelError(
            f"model file {path}: hull geom has contype = {m.geom_contype[h]}, conaffinity = "
            f"{m.geom_conaffinity[h]}, expected hulls to collide with each other (contype & "
            "conaffinity != 0)"
        )
    if np.any(m.geom_pos[h, :2] != 0):
        raise ModelError(
            f"model file {path}: hull geom is offset {_vec(m.geom_pos[h])} from the body origin, expected (0, 0, z)"
        )
    for g in np.flatnonzero(np.isin(m.geom_bodyid, bodies)):
        if g != h and (m.geom_contype[g] or m.geom_conaffinity[g]):
            gname = m.geom(g).name.removeprefix(pre) or f"#{g - m.body_geomadr[b0]}"
            where = (
                ""
                if m.geom_bodyid[g] == b0
                else f" (in child body {m.body(int(m.geom_bodyid[g])).name.removeprefix(pre)!r})"
            )
            raise ModelError(
                f"model file {path}: geom {gname!r}{where} takes part in contacts, expected only the "
                "hull (radius r/2) to collide; set contype=\"0\" conaffinity=\"0\""
            )
    # joint axes in the world frame (at qpos = 0): x, y world-aligned, yaw vertical
    q0 = d.qpos.copy()
    d.qpos[:] = m.qpos0
    mujoco.mj_kinematics(m, d)
    for name, j, ax in zip(robot.joints, jids, ((1, 0, 0), (0, 1, 0), (0, 0, 1))):
        if not np.allclose(d.xaxis[j], ax, atol=1e-9):
            raise ModelError(
                f"model file {path}: joint {name!r} moves along world axis {_vec(d.xaxis[j])}, expected "
                f"{_vec(ax)} (the kernel reads joint coordinates as world positions)"
            )
    # the numerical proof, every robot: hull centre == (qx, qy); body yaw == qth, z axis vertical
    rng = np.random.default_rng(0)
    qa = sim.qadr
    hulls, bids = sim.hull_geoms, sim.body_ids
    try:
        for _ in range(_FRAME_TRIALS):
            q = d.qpos
            q[:] = m.qpos0
            xy = rng.uniform(-50.0, 50.0, (sim.n, 2))
            q[qa[:, 0]], q[qa[:, 1]] = xy[:, 0], xy[:, 1]
            if sim.has_heading:
                th = rng.uniform(-np.pi, np.pi, sim.n)
                q[qa[:, 2]] = th
            mujoco.mj_kinematics(m, d)
            err = np.abs(d.geom_xpos[hulls, :2] - xy).max(axis=1)
            i = int(np.argmax(err))
            if not err[i] <= _FRAME_TOL * (1.0 + np.abs(xy[i]).max()):
                raise ModelError(
                    f"model file {path}: robot {i}'s hull is at world {_vec(d.geom_xpos[hulls[i], :2])} "
                    f"for joint coordinates {_vec(xy[i])}, expected the same (joint coordinates must be "
                    "world positions)"
                )
            if sim.has_heading:
                R = d.xmat[bids].reshape(-1, 3, 3)
                yaw = np.arctan2(R[:, 1, 0], R[:, 0, 0])
                dth = np.abs(np.angle(np.exp(1j * (yaw - th))))
                tilt = np.abs(R[:, 2, 2] - 1.0)
                i = int(np.argmax(np.maximum(dth, tilt)))
                if not (dth[i] <= 1e-9 and tilt[i] <= 1e-9):
                    raise ModelError(
                        f"model file {path}: robot {i}'s body has world yaw {yaw[i]:.6g} rad (z axis "
                        f"{_vec(R[i, :, 2])}) for heading joint {th[i]:.6g} rad, expected the heading "
                        "to be the world yaw about a vertical axis"
                    )
    finally:
        d.qpos[:] = q0
        mujoco.mj_kinematics(m, d)
