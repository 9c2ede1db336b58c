"""MuJoCo's interactive viewer on a recorded run (``mj-saferl view RUN``) or a live one (``mj-saferl run --view``).

A replay sets the scene's qpos from ``log.npz`` sample by sample (the states the episode logged, never a new
simulation) in the run's own ``model.xml``, at real time: space pauses, ``+`` / ``-`` double / halve the speed,
backspace restarts. Without a display the command says so in one line (the viewer needs a desktop session:
``DISPLAY`` or ``WAYLAND_DISPLAY`` on Linux).
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np

# GLFW key codes the viewer's key_callback receives
KEY_SPACE, KEY_MINUS, KEY_EQUAL, KEY_KP_ADD, KEY_KP_SUBTRACT, KEY_BACKSPACE = 32, 45, 61, 334, 333, 259
SPEEDS = (1 / 16, 1 / 8, 1 / 4, 1 / 2, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0)


from .render import RenderError  # noqa: E402  (after the constants, as its author placed it)


class NoDisplayError(RenderError):
    """There is no display to open MuJoCo's interactive viewer on."""


def display_problem() -> str | None:
    """Why the interactive viewer cannot open here, or None."""
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        return (
            "no display (DISPLAY and WAYLAND_DISPLAY are not set): the interactive viewer needs a desktop "
            "session; `mj-saferl render RUN` makes a video instead"
        )
    gl = os.environ.get("MUJOCO_GL", "").lower()
    if gl in ("egl", "osmesa"):
        return (
            f"MUJOCO_GL={gl} selects headless rendering: the interactive viewer needs MUJOCO_GL unset or "
            "glfw; `mj-saferl render RUN` makes a video instead"
        )
    return None


def check_display() -> None:
    reason = display_problem()
    if reason:
        raise NoDisplayError(reason)


class Replay:
    """A run directory's logged states as qpos of its model.xml.

    qpos(k): the scene's qpos at log sample k (positions, unicycle headings; everything else at the start
    keyframe); times: (T,) seconds."""

    def __init__(self, run_dir):
        import mujoco

        d = Path(run_dir)
        for f in ("log.npz", "model.xml"):
            if not (d / f).is_file():
                raise FileNotFoundError(f"run directory {d}: no {f}; expected a directory written by mj-saferl run")
        self.model = mujoco.MjModel.from_xml_path(str(d / "model.xml"))
        self.data = mujoco.MjData(self.model)
        with np.load(d / "log.npz") as z:
            self.times = np.asarray(z["time"], dtype=float)
            self.positions = np.asarray(z["positions"], dtype=float)
            self.headings = np.asarray(z["headings"], dtype=float) if "headings" in z.files else None
        from ..config import load_toml
        from ..robots import get_robot
        from ..robots.registry import robot_name

        # the robot type's joint names (x, y[, heading]) and the scene's name prefix, from the registry
        dyn = (
            load_toml(d / "config.toml").get("dynamics", "integrator")
            if (d / "config.toml").is_file()
            else ("integrator" if self.headings is None else "unicycle")
        )
        joints = get_robot(dyn).joints
        m = self.model
        n = self.positions.shape[1]
        self.n = n
        self.qx = np.array([m.jnt_qposadr[m.joint(robot_name(i, joints[0])).id] for i in range(n)])
        self.qy = np.array([m.jnt_qposadr[m.joint(robot_name(i, joints[1])).id] for i in range(n)])
        self.qth = (
            np.array([m.jnt_qposadr[m.joint(robot_name(i, joints[2])).id] for i in range(n)])
            if self.headings is not None and len(joints) > 2
            else None
        )
        self.q0 = m.key_qpos[0].copy() if m.nkey else m.qpos0.copy()

    def qpos(self, k: int) -> np.ndarray:
        q = self.q0.copy()
        q[self.qx] = self.positions[k, :, 0]
        q[self.qy] = self.positions[k, :, 1]
        if self.qth is not None:
            q[self.qth] = self.headings[k]
        return q

    def index_at(self, t: float) -> int:
        return int(np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, len(self.times) - 1))

    def show(self, k: int) -> None:
        import mujoco

        self.data.qpos[:] = self.qpos(k)
        self.data.time = self.times[k]
        mujoco.mj_forward(self.model, self.data)


def view(run_dir, speed: float = 1.0, loop: bool = False) -> None:
    """Replay ``run_dir`` in MuJoCo's viewer at ``speed`` x real time until the window is closed."""
    check_display()
    import mujoco.viewer

    rep = Replay(run_dir)
    state = {"paused": False, "speed": float(speed), "restart": False}

    def key(code: int) -> None:
        if code == KEY_SPACE:
            state["paused"] = not state["paused"]
        elif code in (KEY_EQUAL, KEY_KP_ADD, KEY_MINUS, KEY_KP_SUBTRACT):
            up = code in (KEY_EQUAL, KEY_KP_ADD)
            i = int(np.argmin(np.abs(np.log(np.array(SPEEDS) / state["speed"]))))
            state["speed"] = SPEEDS[min(i + 1, len(SPEEDS) - 1) if up else max(i - 1, 0)]
            print(f"speed {state['speed']:g}x", flush=True)
        elif code == KEY_BACKSPACE:
            state["restart"] = True

    print(
        f"viewing {run_dir}: {rep.times[-1]:.2f} s, {rep.n} robots; space: pause, +/-: speed, backspace: restart",
        flush=True,
    )
    t_sim = float(rep.times[0])
    with mujoco.viewer.launch_passive(rep.model, rep.data, key_callback=key) as v:
        last = time.perf_counter()
        while v.is_running():
            now = time.perf_counter()
            if state["restart"]:
                t_sim, state["restart"] = float(rep.times[0]), False
            elif not state["paused"]:
                t_sim += (now - last) * state["speed"]
                if t_sim > rep.times[-1]:
                    t_sim = float(rep.times[0]) if loop else float(rep.times[-1])
            last = now
            with v.lock():
                rep.show(rep.index_at(t_sim))
            v.sync()
            time.sleep(1 / 60)


class LiveView:
    """The viewer on a running episode: ``__call__(sim, t)`` after each chunk of control steps shows the
    state and waits until the wall clock has caught up with simulated time (real time)."""

    def __init__(self, speed: float = 1.0):
        check_display()
        self.speed, self.viewer, self.t0 = float(speed), None, None

    def __call__(self, sim, t: float) -> bool:
        import mujoco.viewer

        if self.viewer is None:
            self.viewer = mujoco.viewer.launch_passive(sim.model, sim.data)
            self.t0 = time.perf_counter() - t / self.speed
        if not self.viewer.is_running():
            return False
        self.viewer.sync()
        wait = self.t0 + t / self.speed - time.perf_counter()
        if wait > 0:
            time.sleep(wait)
        return True

    def close(self) -> None:
        if self.viewer is not None:
            self.viewer.close()


__all__ = ["view", "Replay", "LiveView", "NoDisplayError", "display_problem", "check_display"]
