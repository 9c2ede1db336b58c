"""Offscreen MP4 of a recorded episode: the logged states replayed into MuJoCo, seen from above.

A run directory (or an in-memory :class:`~mj_saferl.episode.EpisodeResult`) is replayed, never re-simulated:
each frame sets ``qpos`` from ``log.npz`` and runs ``mj_kinematics``. What a frame shows is built once,
as extra geoms of a private copy of the scene (``MjSpec``), so the per-frame work is a few numpy
assignments into model/data arrays plus MuJoCo's own render and read-back:

- each robot in its own colour (:func:`robot_colors`, shared with :mod:`mj_saferl.figures`), drawn at
  least a few pixels wide, with a dark heading bar for unicycles;
- its index beside it (up to ``MAX_ID_LABELS`` robots);
- its goal as a diamond in the same colour, its start as a small dot, for unicycles the goal region
  (radius ``goal_radius``) as a pale disc;
- a fading trail of its recent path, the safety disc r around it, optionally the detection disc R;
- robots that reached their goal region (inactive) faded and without discs;
- simulation time, speed-up and the current minimum pair distance burnt in with MuJoCo's own font, on a dark
  panel (the overlay drawn HUD_PASSES times: its translucent box alone is mid-grey on the light floor).

OpenGL backend: ``MUJOCO_GL`` when the user set it, else EGL, else OSMesa, probed in a subprocess
(:func:`gl_backend`). MuJoCo's ``mujoco.Renderer`` binds its GL backend when ``mujoco`` is first
imported, usually long before a video is asked for, so this module makes the context itself
(``mujoco.egl`` / ``mujoco.osmesa``) and drives ``MjrContext`` / ``MjvScene`` the way
``mujoco.Renderer`` does.
"""

from __future__ import annotations

import colorsys
import functools
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from ..artefacts import atomic_path, mp4_problem, partial_name
from ..config import ConfigError
from ..robots.registry import robot_name

__all__ = ["RenderError", "robot_colors", "gl_backend", "ReplayRenderer", "render_video", "frame_times"]


class RenderError(RuntimeError):
    """Offscreen rendering is impossible here, or the video cannot be written; the message says what to do."""


# -- colours (shared with figures.py) ---------------------------------------------------------------

# ten well separated hues (the usual "category 10" set); beyond ten robots, evenly spaced hues
# category-10 with its grey replaced by navy: grey is how arrived (faded) robots look
_BASE_COLORS = (
    "#1f77b4",
    "#ff7f0e",
    "#2ca02c",
    "#d62728",
    "#9467bd",
    "#8c564b",
    "#e377c2",
    "#1a1a66",
    "#bcbd22",
    "#17becf",
)


def robot_colors(n: int) -> np.ndarray:
    """(n, 3) RGB in [0, 1], one colour per robot; the video and every figure use these.

    Up to 10 robots: the category-10 palette (grey swapped for navy). More: hues spread by the golden angle with
    alternating lightness, so neighbouring indices stay distinguishable.
    """
    if n <= len(_BASE_COLORS):
        return np.array([[int(h[k : k + 2], 16) / 255.0 for k in (1, 3, 5)] for h in _BASE_COLORS[:n]]).reshape(n, 3)
    out = np.empty((n, 3))
    for i in range(n):
        hue = (i * 0.618033988749895) % 1.0
        light = (0.45, 0.6, 0.35)[i % 3]
        out[i] = colorsys.hls_to_rgb(hue, light, 0.75)
    return out


# -- GL backend ---------------------------------------------------------------------------------------

_BACKENDS = ("egl", "osmesa")
_PACKAGES = {"egl": "libegl1", "osmesa": "libosmesa6"}
_USER_BACKENDS = ("egl", "osmesa", "glfw")

_PROBE = r"""
import sys
backend = sys.argv[1]
import mujoco
mod = __import__("mujoco." + backend, fromlist=["GLContext"])
ctx = mod.GLContext(16, 16)
ctx.make_current()
m = mujoco.MjModel.from_xml_string("<mujoco><worldbody><geom size='1'/></worldbody></mujoco>")
con = mujoco.MjrContext(m, mujoco.mjtFontScale.mjFONTSCALE_100)
mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, con)
con.free()
ctx.free()
print("ok")
"""


def _install_hint() -> str:
    return (
        "install one of them: on Debian/Ubuntu `sudo apt-get install libegl1` (EGL, preferred) or "
        "`sudo apt-get install libosmesa6` (OSMesa, software rendering), then retry; "
        "MUJOCO_GL=egl or MUJOCO_GL=osmesa forces one"
    )


def _probe(backend: str) -> tuple[bool, str]:
    """Can a fresh Python make a MuJoCo GL context with this backend? (ok, reason if not)."""
    env = dict(os.environ, MUJOCO_GL=backend, PYOPENGL_PLATFORM=backend)
    try:
        p = subprocess.run(
            [sys.executable, "-c", _PROBE, backend], env=env, capture_output=True, text=True, timeout=120
        )
    except (OSError, subprocess.TimeoutExpired) as exc:
        return False, f"probe failed: {exc}"
    if p.returncode == 0 and p.stdout.strip().endswith("ok"):
        return True, ""
    lines = [ln.strip() for ln in (p.stderr or p.stdout).strip().splitlines() if ln.strip()]
    return False, lines[-1] if lines else f"exit status {p.returncode}"


@functools.lru_cache(maxsize=None)
def gl_backend() -> str:
    """The OpenGL backend this process renders with: "egl", "osmesa" (or "glfw" if MUJOCO_GL says so).

    MUJOCO_GL, when set, is obeyed (and not probed). Otherwise EGL, then OSMesa, each tried in a
    subprocess so a failing backend cannot poison this process's PyOpenGL. Cached per process
    (``gl_backend.cache_clear()`` to probe again). Raises RenderError with an install hint.
    """
    user = os.environ.get("MUJOCO_GL", "").strip().lower()
    if user:
        if user not in _USER_BACKENDS:
            raise RenderError(
                f"MUJOCO_GL={user!r} is not an offscreen OpenGL backend MuJoCo knows; expected "
                "'egl' or 'osmesa' (or unset it to choose automatically: EGL, then OSMesa)"
            )
        return user
    platform = os.environ.get("PYOPENGL_PLATFORM", "").strip().lower()
    if "OpenGL" in sys.modules and platform:
        # PyOpenGL is already bound to a platform in this process: only that one can work
        candidates: tuple[str, ...] = (platform,) if platform in _BACKENDS else ()
    else:
        candidates = _BACKENDS
    reasons = []
    for b in candidates:
        ok, why = _probe(b)
        if ok:
            return b
        reasons.append(f"{b}: {why}")
    if not candidates:
        reasons.append(f"PyOpenGL is already loaded for PYOPENGL_PLATFORM={platform!r}")
    raise RenderError(
        "offscreen rendering needs OpenGL, but neither EGL nor OSMesa works here ("
        + "; ".join(reasons)
        + "). To make videos, "
        + _install_hint()
        + "."
    )


def _gl_context(width: int, height: int):
    backend = gl_backend()
    try:
        import importlib

        mod = importlib.import_module(f"mujoco.{backend}")
        ctx = mod.GLContext(width, height)
        ctx.make_current()
    except Exception as exc:  # ImportError, RuntimeError, PyOpenGL errors
        hint = _install_hint() if backend in _BACKENDS else "set MUJOCO_GL=egl or MUJOCO_GL=osmesa"
        raise RenderError(f"cannot create a {backend} OpenGL context ({type(exc).__name__}: {exc}); {hint}") from None
    return ctx


# -- the replayed run ---------------------------------------------------------------------------------


class _Run:
    """What a replay needs from a run: config, summary, log arrays, goals, and the scene (path or XML)."""

    def __init__(self, source):
        from ..scenarios import make_episode
        from ..config import resolve

        if isinstance(source, (str, os.PathLike)):
            d = Path(source)
            if not d.is_dir():
                raise RunDirError(f"run directory: {d} does not exist or is not a directory")
            for f in ("log.npz", "config.toml", "summary.json"):
                if not (d / f).is_file():
                    raise RunDirError(f"run directory {d}: no {f}; expected a directory written by mj-saferl run")
            self.cfg = resolve(file=d / "config.toml")
            self.summary = _read_summary(d / "summary.json")
            self.log = _read_log(d / "log.npz")
            self.model_path = d / "model.xml" if (d / "model.xml").is_file() else None
            self.name = d.name
        elif hasattr(source, "log") and hasattr(source, "config"):
            self.cfg, self.summary, self.log = source.config, source.summary, source.log
            out = getattr(source, "out", None)
            self.model_path = (
                Path(out) / "model.xml" if out is not None and (Path(out) / "model.xml").is_file() else None
            )
            self.name = Path(out).name if out is not None else f"{self.cfg.dynamics}-x{self.cfg.robots}"
        else:
            raise TypeError(f"source: got {type(source).__name__}, expected a run directory path or an EpisodeResult")
        _check_log(self.log, self.cfg, getattr(self, "name", "run"))
        self.time = np.asarray(self.log["time"], dtype=float)
        self.positions = np.asarray(self.log["positions"], dtype=float)
        self.n = self.positions.shape[1]
        self.headings = np.asarray(self.log["headings"], dtype=float) if "headings" in self.log else None
        self.active = (
            np.asarray(self.log["active"], dtype=bool)
            if "active" in self.log
            else np.ones(self.positions.shape[:2], dtype=bool)
        )
        self.min_distance = np.asarray(self.log["min_distance"], dtype=float)
        eta = int(np.asarray(self.log["weights"]).shape[2]) if "weights" in self.log else 1
        self.goals = np.asarray(make_episode(self.cfg, eta).goals, dtype=float)
        self.r = float(self.summary.get("safety_distance", self.cfg.safety_distance))
        self.R = float(self.summary.get("detection_radius", self.cfg.detection_radius))
        from ..robots import get_robot

        self.robot = get_robot(self.cfg.dynamics)
        self.goal_regions = self.robot.removes_at_goal  # arrivals leave the scene: regions, "arrived"
        self.heading_marker = bool(self.robot.render.get("heading_marker", self.robot.heading))

    def scene_spec(self):
        import mujoco

        if self.model_path is not None:
            try:
                spec = mujoco.MjSpec.from_file(str(self.model_path))
                spec.compile()
                return spec
            except Exception as exc:  # noqa: BLE001 - MuJoCo's parse / compile errors
                raise RunDirError(
                    f"run directory: {self.model_path} does not load in MuJoCo "
                    f"({' '.join(str(exc).split())[:200]}); expected the model.xml mj-saferl run "
                    "wrote"
                ) from None
        from ..sim import build_scene_xml

        from ..scenarios import episode_obstacles

        xml = build_scene_xml(
            self.robot,
            self.n,
            self.r / 2,
            self.cfg.timestep,
            8.0,
            Path(self.cfg.robot_file) if self.cfg.robot_file else None,
            obstacles=episode_obstacles(self.cfg),
        )
        return mujoco.MjSpec.from_string(xml)

    def index_at(self, t):
        """Index of the last logged sample at or before time(s) t."""
        return np.clip(np.searchsorted(self.time, t, side="right") - 1, 0, len(self.time) - 1)


class RunDirError(ConfigError):
    """A run directory (or its files) that cannot be replayed: named, with what is wrong."""


LOG_KEYS = ("time", "positions", "min_distance", "max_error", "weights")  # what replays and figures read


def _read_summary(path: Path) -> dict:
    def bad_constant(name):
        raise ValueError(f"non-standard JSON constant {name}")

    try:
        s = json.loads(path.read_text(encoding="utf-8"), parse_constant=bad_constant)
    except (OSError, UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise RunDirError(
            f"run directory: {path} is not valid JSON ({type(exc).__name__}: {' '.join(str(exc).split())[:120]})"
        ) from None
    if not isinstance(s, dict):
        raise RunDirError(f"run directory: {path} holds a {type(s).__name__}, expected a JSON object")
    return s


def _read_log(path: Path) -> dict:
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except Exception as exc:  # noqa: BLE001 - zipfile / zlib / numpy format errors of a damaged file
        raise RunDirError(
            f"run directory: {path} cannot be read ({type(exc).__name__}: "
            f"{' '.join(str(exc).split())[:120]}); expected the log.npz mj-saferl run wrote"
        ) from None


def _check_log(log: dict, cfg, name: str) -> None:
    """Keys, shapes and finiteness of a replayed log (one line naming what is wrong)."""
    missing = [k for k in LOG_KEYS if k not in log]
    if missing:
        raise RunDirError(f"log of {name}: no {', '.join(missing)}; expected the arrays {list(LOG_KEYS)}")
    t = np.asarray(log["time"])
    T = len(t) if t.ndim == 1 else -1
    if T < 1:
        raise RunDirError(f"log of {name}: time has shape {t.shape}, expected (T,) with T >= 1")
    N = cfg.robots
    want = {"positions": (T, N, 2), "min_distance": (T,), "max_error": (T,), "active": (T, N), "headings": (T, N)}
    for k, shape in want.items():
        if k in log and np.shape(log[k]) != shape:
            raise RunDirError(
                f"log of {name}: {k} has shape {np.shape(log[k])}, expected {shape} (T = {T} samples, robots = {N})"
            )
    W = np.asarray(log["weights"])
    if W.ndim != 3 or W.shape[:2] != (T, N):
        raise RunDirError(f"log of {name}: weights has shape {W.shape}, expected ({T}, {N}, eta)")
    for k in ("time", "positions") + (("headings",) if "headings" in log else ()):
        a = np.asarray(log[k])
        if a.dtype.kind not in "fiu":
            raise RunDirError(f"log of {name}: {k} has dtype {a.dtype}, expected numbers")
        bad = ~np.isfinite(a.reshape(T, -1)).all(axis=1)
        if bad.any():
            k0 = int(np.argmax(bad))
            raise RunDirError(
                f"log of {name}: {k} is not finite from sample {k0} on; expected finite values "
                "(a run that stopped non-finite has nothing to draw after that)"
            )
    if np.any(np.diff(t) < 0):
        raise RunDirError(f"log of {name}: time decreases, expected non-decreasing sample times")


MAX_SIDE = 4096  # pixels, width and height (even: H.264 with yuv420p)
MAX_FPS = 240.0
MAX_VIDEO_SECONDS = 3600.0
MAX_FRAMES = 100_000  # ~1 h at 30 fps


def check_video_size(width, height, fps, video_seconds=None, prefix: str = "") -> None:
    """The video's size limits, before anything renders (ConfigError naming the argument and the number)."""
    for k, v in (("width", width), ("height", height)):
        if isinstance(v, bool) or not isinstance(v, int) or not 16 <= v <= MAX_SIDE or v % 2:
            raise ConfigError(f"{prefix}{k}: got {v!r}, expected an even number of pixels from 16 to {MAX_SIDE}")
    if not 0 < fps <= MAX_FPS:
        raise ConfigError(f"{prefix}fps: got {fps!r}, expected > 0 and <= {MAX_FPS:g}")
    if video_seconds is not None:
        k = f"{prefix}video-seconds" if prefix else "video_seconds"
        if not 0 < video_seconds <= MAX_VIDEO_SECONDS:
            raise ConfigError(f"{k}: got {video_seconds!r}, expected > 0 and <= {MAX_VIDEO_SECONDS:g} s")
        if round(video_seconds * fps) > MAX_FRAMES:
            raise ConfigError(
                f"{k}: {video_seconds:g} s at {fps:g} fps is {round(video_seconds * fps):,} frames, "
                f"expected at most {MAX_FRAMES:,}"
            )


HUD_PASSES = 3  # overlay passes per text block: the floor under it from ~50 % to ~15 % of its brightness
MAX_ID_LABELS = 40  # robots labelled with their index in video frames (more would clutter)
QUIET_FRACTION = 0.02  # motion below this fraction of the run's peak speed counts as still
QUIET_TAIL_S = 1.0  # seconds of stillness the video keeps after the last motion


def quiet_end(log_time: np.ndarray, positions: np.ndarray, active: np.ndarray | None = None) -> float:
    """The time the video ends by default: QUIET_TAIL_S after the last logged sample at which some active robot
    still moved faster than QUIET_FRACTION of the run's peak speed (robots creeping to their goals
    asymptotically, or all arrived); the log's end if motion never stops."""
    t = np.asarray(log_time, dtype=float)
    if len(t) < 3:
        return float(t[-1])
    dt = np.diff(t)
    v = np.linalg.norm(np.diff(positions, axis=0), axis=2) / np.maximum(dt, 1e-12)[:, None]  # (T-1, N)
    if active is not None:
        v = np.where(active[1:], v, 0.0)
    speed = v.max(axis=1)
    peak = float(speed.max())
    if not peak > 0:
        return float(t[-1])
    moving = np.flatnonzero(speed > QUIET_FRACTION * peak)
    return float(min(t[-1], t[moving[-1] + 1] + QUIET_TAIL_S))


def frame_times(
    log_time: np.ndarray, fps: float, video_seconds: float | None, t_end: float | None = None
) -> np.ndarray:
    """Simulation times of the video frames: round(video_seconds * fps) frames evenly over the log up to t_end
    (default the log's end; see :func:`quiet_end`).

    video_seconds None: real time for spans up to 20 s, else a 20 s time-lapse.
    """
    t0, t1 = float(log_time[0]), float(log_time[-1])
    if t_end is not None:
        t1 = min(t1, max(t0, float(t_end)))
    span = t1 - t0
    if video_seconds is None:
        video_seconds = min(span, 20.0) if span > 0 else 1.0
    if not video_seconds > 0:
        raise ValueError(f"video_seconds: got {video_seconds!r}, expected > 0")
    if not fps > 0:
        raise ValueError(f"fps: got {fps!r}, expected > 0")
    n = max(1, int(round(video_seconds * fps)))
    return np.linspace(t0, t1, n) if n > 1 else np.array([t1])


_FLOOR_RGB = np.array([0.97, 0.97, 0.96])


def _blend(rgb, alpha):
    """Colour rgb seen with opacity alpha over the floor, as an opaque colour.

    Everything drawn is opaque (pre-blended): MuJoCo draws transparent geoms in extra sorted passes,
    which on a CPU rasteriser costs several times more than the opaque geom.
    """
    a = np.asarray(alpha, dtype=float)[..., None]
    return a * np.asarray(rgb, dtype=float) + (1 - a) * _FLOOR_RGB


def _yaw_quat(theta: np.ndarray) -> np.ndarray:
    """(k, 4) quaternions of rotations by theta about z."""
    q = np.zeros((len(theta), 4))
    q[:, 0] = np.cos(theta / 2)
    q[:, 3] = np.sin(theta / 2)
    return q


def _nice_step(span: float) -> float:
    """A grid spacing of 1, 2 or 5 x 10^k giving roughly 6-15 lines over span."""
    raw = span / 10
    k = np.floor(np.log10(raw))
    for m in (1, 2, 5, 10):
        if m * 10**k >= raw:
            return float(m * 10**k)
    return float(10 ** (k + 1))


def _fmt(x: float) -> str:
    return f"{x:.3g}" if abs(x) < 1000 else f"{x:.0f}"


class ReplayRenderer:
    """Renders frames of a recorded run at given simulation times.

    source: run directory or EpisodeResult; width, height: pixels (even, for H.264);
    show_detection: draw each robot's detection disc R; shadows: MuJoCo shadows (about 8x slower on CPU);
    trail_seconds: length of the fading trail in simulation seconds (default a quarter of the run);
    antialias: 4x multisampling (smoother edges; off by default: about 2x slower on a CPU rasteriser).
    Use as a context manager, or call close(). Frames are (height, width, 3) uint8, top row first.
    """

    _Z_GRID, _Z_REGION, _Z_DETECT, _Z_TRAIL, _Z_SAFETY, _Z_MARK = 0.002, 0.006, 0.010, 0.014, 0.022, 0.026

    def __init__(
        self,
        source,
        width: int = 1280,
        height: int = 720,
        show_detection: bool = False,
        shadows: bool = False,
        trail_seconds: float | None = None,
        antialias: bool = False,
        trail_segments: int | None = None,
    ):
        gl_backend()  # before importing mujoco: an invalid MUJOCO_GL fails here with a clear message
        import mujoco

        for name, v in (("width", width), ("height", height)):
            if not isinstance(v, (int, np.integer)) or v < 16 or v % 2:
                raise ValueError(f"{name}: got {v!r}, expected an even integer >= 16 (H.264 needs even sizes)")
        self.width, self.height = int(width), int(height)
        self.run = run = _Run(source)
        self.show_detection = bool(show_detection)
        n = run.n
        span = float(run.time[-1] - run.time[0])
        self.trail_seconds = float(trail_seconds) if trail_seconds is not None else max(0.25 * span, 1e-9)
        self.trail_segments = int(trail_segments) if trail_segments else int(np.clip(1200 // max(n, 1), 4, 24))
        self.colors = robot_colors(n)

        # framing: every start, goal and visited point, plus the discs that may stick out
        pts = np.concatenate([run.positions.reshape(-1, 2), run.goals])
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        pad = max(
            0.06 * float(np.max(hi - lo)),
            2 * run.r,
            run.cfg.goal_radius if run.goal_regions else 0.0,
            run.R if show_detection else 0.0,
            0.2,
        )
        lo, hi = lo - pad, hi + pad
        aspect = self.width / self.height
        # text boxes: top-left (state, 3-4 lines), top-right (key, 1-2 lines), bottom-left (run, 1 line).
        # In frames narrower than 16:10 they get their own strips above and below the arena.
        self.font_scale = 50 if self.height < 300 else 100 if self.height < 600 else 150 if self.height < 900 else 200
        line_px = 0.235 * self.font_scale
        top_px, bottom_px = ((4 if run.goal_regions else 3) + 0.5) * line_px, 1.5 * line_px
        if aspect >= 1.6:
            top_px = bottom_px = 0.0
        free = self.height - top_px - bottom_px
        view_h = max((hi[1] - lo[1]) * self.height / free, (hi[0] - lo[0]) / aspect)
        px = view_h / self.height
        centre = (lo + hi) / 2 + np.array([0.0, (top_px - bottom_px) / 2 * px])
        self.view = (centre, view_h)
        px = view_h / self.height  # metres per pixel
        self.metres_per_pixel = px
        self.grid_step = _nice_step(view_h * 0.75)

        spec = run.scene_spec()
        self._decorate(spec, mujoco, centre, view_h, aspect, px, shadows, antialias)
        try:
            self.model = spec.compile()
        except Exception as exc:
            raise RenderError(f"scene of {run.name} does not compile for rendering: {exc}") from None
        m = self.model
        self.data = mujoco.MjData(m)
        # addresses, all by name
        rt = run.robot
        self._qx = np.array([m.jnt_qposadr[m.joint(robot_name(i, rt.joints[0])).id] for i in range(n)])
        self._qy = np.array([m.jnt_qposadr[m.joint(robot_name(i, rt.joints[1])).id] for i in range(n)])
        self._qyaw = (
            np.array([m.jnt_qposadr[m.joint(robot_name(i, rt.joints[2])).id] for i in range(n)])
            if run.headings is not None
            else None
        )
        base = np.array([m.body(robot_name(i, rt.body)).id for i in range(n)])
        # slide qpos = world position - (body's rest position - joint ref); model.xml has ref = rest position
        self._offset = m.body_pos[base, :2] - np.stack([m.qpos0[self._qx], m.qpos0[self._qy]], axis=1)
        self._hull = np.array([m.geom(robot_name(i, rt.hull)).id for i in range(n)])
        self._safety = np.array([m.geom(f"viz{i}_safety").id for i in range(n)])
        self._detect = np.array([m.geom(f"viz{i}_detect").id for i in range(n)]) if show_detection else None
        self._heading = np.array([m.geom(f"viz{i}_heading").id for i in range(n)]) if run.heading_marker else None
        K = self.trail_segments
        self._trail = np.array([[m.geom(f"viz{i}_trail{k}").id for k in range(K)] for i in range(n)])
        m.geom_sameframe[self._trail.ravel()] = 0  # positions written per frame into geom_pos/quat
        self._rgba_active = m.geom_rgba.copy()
        self._rgba_hull_faded = np.concatenate([_blend(self.colors, 0.35), np.ones((n, 1))], axis=1)
        self._trail_width = 2.5 * px
        self._last_active = None

        self._ctx = _gl_context(self.width, self.height)
        try:
            self._con = mujoco.MjrContext(m, int(self.font_scale))
            mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._con)
        except Exception as exc:
            self._ctx.free()
            raise RenderError(f"cannot set up MuJoCo's renderer ({exc})") from None
        self._scene = mujoco.MjvScene(m, maxgeom=m.ngeom + 16)
        self._scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = bool(shadows)
        for f in ("mjRND_REFLECTION", "mjRND_SKYBOX", "mjRND_HAZE", "mjRND_FOG"):
            self._scene.flags[getattr(mujoco.mjtRndFlag, f)] = False
        self._opt = mujoco.MjvOption()
        self._opt.sitegroup[2] = 0  # model.xml's goal sites: the frame draws its own goal markers
        self._cam = mujoco.MjvCamera()
        self._cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._cam.fixedcamid = m.camera("top").id
        self._rect = mujoco.MjrRect(0, 0, self.width, self.height)
        self._buf = np.empty((self.height, self.width, 3), dtype=np.uint8)
        mujoco.mj_forward(m, self.data)
        self._mj = mujoco
        self._speed = None

    # -- scene construction (once) ---------------------------------------------------------------
    def _decorate(self, spec, mujoco, centre, view_h, aspect, px, shadows, antialias):
        run, n = self.run, self.run.n
        G = mujoco.mjtGeom
        vis = spec.visual
        vis.global_.offwidth = max(int(vis.global_.offwidth), self.width)
        vis.global_.offheight = max(int(vis.global_.offheight), self.height)
        vis.quality.offsamples = 4 if antialias else 0
        vis.quality.numslices = 24
        vis.quality.shadowsize = 4096 if shadows else 0
        # flat 2-D look: ambient light only, so every pixel shows its geom's colour exactly (the same
        # colours as the figures) wherever it is in the frame
        vis.headlight.ambient = [1.0, 1.0, 1.0]
        vis.headlight.diffuse = [0.0, 0.0, 0.0]
        vis.headlight.specular = [0.0, 0.0, 0.0]
        if shadows:
            spec.worldbody.add_light(
                name="viz_sun",
                pos=[centre[0] - 3, centre[1] - 3, 15],
                dir=[0.2, 0.2, -1],
                castshadow=True,
                diffuse=[0.3, 0.3, 0.3],
            )
        half_w, half_h = view_h * aspect / 2, view_h / 2
        floor = spec.geom("floor")
        if floor is not None:
            floor.material = ""
            floor.rgba = list(_FLOOR_RGB) + [1.0]
            floor.pos = [centre[0], centre[1], 0]
            floor.size = [half_w * 1.1, half_h * 1.1, max(half_w, half_h)]  # 3rd: render grid spacing
        cam = spec.camera("top")
        cam.pos = [centre[0], centre[1], 5.0]
        cam.fovy = float(view_h)
        cam.proj = mujoco.mjtProjection.mjPROJ_ORTHOGRAPHIC

        def world_geom(name, gtype, size, pos, rgba, quat=(1, 0, 0, 0)):
            spec.worldbody.add_geom(
                name=name,
                type=gtype,
                size=list(size),
                pos=list(pos),
                quat=list(quat),
                rgba=list(rgba),
                contype=0,
                conaffinity=0,
                group=0,
                mass=0,
            )

        # grid lines every grid_step metres (light grey)
        step = self.grid_step
        lw = 0.9 * px
        xs = np.arange(np.ceil((centre[0] - half_w) / step), np.floor((centre[0] + half_w) / step) + 1) * step
        ys = np.arange(np.ceil((centre[1] - half_h) / step), np.floor((centre[1] + half_h) / step) + 1) * step
        for k, x in enumerate(xs):
            c = 0.78 if abs(x) < 1e-9 else 0.86
            world_geom(f"viz_gridx{k}", G.mjGEOM_BOX, (lw, half_h, 1e-4), (x, centre[1], self._Z_GRID), (c, c, c, 1))
        for k, y in enumerate(ys):
            c = 0.78 if abs(y) < 1e-9 else 0.86
            world_geom(f"viz_gridy{k}", G.mjGEOM_BOX, (half_w, lw, 1e-4), (centre[0], y, self._Z_GRID), (c, c, c, 1))

        hull_r = max(run.r / 2, 4.5 * px)  # robots at least ~9 px across (drawn enlarged if need be)
        self.hull_radius = hull_r
        diamond = max(7.0 * px, 0.6 * run.r)
        starts = run.positions[0]
        K = self.trail_segments
        trail_rgb = _blend(self.colors[:, None, :], np.linspace(0.2, 1.0, K)[None, :])  # (N, K, 3)
        for i in range(n):
            col = list(self.colors[i])
            gx, gy = run.goals[i]
            if run.goal_regions:
                world_geom(
                    f"viz{i}_region",
                    G.mjGEOM_CYLINDER,
                    (run.cfg.goal_radius, 1e-4, 0),
                    (gx, gy, self._Z_REGION),
                    list(_blend(col, 0.13)) + [1.0],
                )
            world_geom(
                f"viz{i}_goal",
                G.mjGEOM_BOX,
                (diamond / 1.414, diamond / 1.414, 1e-4),
                (gx, gy, self._Z_MARK),
                col + [1.0],
                quat=(np.cos(np.pi / 8), 0, 0, np.sin(np.pi / 8)),
            )
            world_geom(
                f"viz{i}_start",
                G.mjGEOM_CYLINDER,
                (2.5 * px, 1e-4, 0),
                (starts[i, 0], starts[i, 1], self._Z_MARK),
                list(_blend(col, 0.6)) + [1.0],
            )
            zt = self._Z_TRAIL + 0.001 * (i % 8)  # crossing trails of two robots do not z-fight
            for k in range(K):
                world_geom(
                    f"viz{i}_trail{k}",
                    G.mjGEOM_BOX,
                    (1e-3, 1e-3, 1e-4),
                    (starts[i, 0] + 1e-3, starts[i, 1], zt),
                    list(trail_rgb[i, k]) + [0.0],
                )
            body = spec.body(robot_name(i, run.robot.body))
            bz = float(body.pos[2])
            hull = spec.geom(robot_name(i, run.robot.hull))
            hull.rgba = col + [1.0]
            hull.type = G.mjGEOM_CYLINDER  # a flat disc: lit evenly from above, exactly the robot's colour
            hull.size = [hull_r, 0.02, 0]
            for g in body.geoms:  # the robot file's own markers (e.g. the unicycle's nose)
                if g.name != robot_name(i, run.robot.hull):
                    g.rgba = [0, 0, 0, 0]
            body.add_geom(
                name=f"viz{i}_safety",
                type=G.mjGEOM_CYLINDER,
                size=[run.r, 1e-4, 0],
                pos=[0, 0, self._Z_SAFETY - bz],
                rgba=list(_blend(col, 0.35)) + [1.0],
                contype=0,
                conaffinity=0,
                mass=0,
            )
            if self.show_detection:  # translucent: overlapping discs stay visible (slower)
                body.add_geom(
                    name=f"viz{i}_detect",
                    type=G.mjGEOM_CYLINDER,
                    size=[run.R, 1e-4, 0],
                    pos=[0, 0, self._Z_DETECT - bz],
                    rgba=col + [0.08],
                    contype=0,
                    conaffinity=0,
                    mass=0,
                )
            if run.heading_marker:
                L = 1.35 * hull_r
                body.add_geom(
                    name=f"viz{i}_heading",
                    type=G.mjGEOM_BOX,
                    size=[L / 2, max(1.2 * px, 0.15 * hull_r), 1e-3],
                    pos=[L / 2, 0, 0.025],
                    rgba=[0.08, 0.08, 0.08, 1],
                    contype=0,
                    conaffinity=0,
                    mass=0,
                )

    # -- per frame ---------------------------------------------------------------------------------
    def _set_state(self, t: float, full_trail: bool = False) -> int:
        run, m, d = self.run, self.model, self.data
        k = int(run.index_at(t))
        p = run.positions[k]
        d.qpos[self._qx] = p[:, 0] - self._offset[:, 0]
        d.qpos[self._qy] = p[:, 1] - self._offset[:, 1]
        if self._qyaw is not None:
            d.qpos[self._qyaw] = run.headings[k]
        # trail: K segments between log samples at evenly spaced times over the last trail_seconds
        K = self.trail_segments
        t_from = float(run.time[0]) if full_trail else max(t - self.trail_seconds, float(run.time[0]))
        tt = np.linspace(t_from, t, K + 1)
        idx = run.index_at(tt)
        idx[-1] = k
        pts = run.positions[idx]  # (K+1, N, 2)
        a, b = pts[:-1], pts[1:]
        mid = 0.5 * (a + b)
        dv = b - a
        length = np.sqrt(np.einsum("knj,knj->kn", dv, dv))
        ang = np.arctan2(dv[..., 1], dv[..., 0])
        ids = self._trail.T  # (K, N)
        m.geom_pos[ids, 0] = mid[..., 0]
        m.geom_pos[ids, 1] = mid[..., 1]
        m.geom_quat[ids] = _yaw_quat(ang.ravel()).reshape(K, -1, 4)
        m.geom_size[ids, 0] = 0.5 * length + 0.5 * self._trail_width
        m.geom_size[ids, 1] = 0.5 * self._trail_width
        m.geom_rgba[ids, 3] = (length > 1e-9).astype(float)  # zero-length segments: not drawn
        # arrived robots: faded, no discs
        act = run.active[k]
        if self._last_active is None or not np.array_equal(act, self._last_active):
            off = ~act
            m.geom_rgba[self._hull] = self._rgba_active[self._hull]
            m.geom_rgba[self._hull[off]] = self._rgba_hull_faded[off]
            m.geom_rgba[self._safety] = self._rgba_active[self._safety]
            m.geom_rgba[self._safety[off], 3] = 0.0
            if self._detect is not None:
                m.geom_rgba[self._detect] = self._rgba_active[self._detect]
                m.geom_rgba[self._detect[off], 3] = 0.0
            if self._heading is not None:
                m.geom_rgba[self._heading] = self._rgba_active[self._heading]
                m.geom_rgba[self._heading[off], :3] = _blend(np.zeros(3), 0.35)
            self._last_active = act.copy()
        self._mj.mj_kinematics(m, d)
        self._mj.mj_camlight(m, d)
        return k

    def _text(self, t: float, k: int) -> tuple[str, str, str, str]:
        run = self.run
        dmin = float(run.min_distance[k])
        dtxt = f"{dmin:.3f} m" if np.isfinite(dmin) else "-"
        if np.isfinite(dmin) and dmin <= run.r:
            dtxt += "  <= r !"
        labels = ["time", "min distance", "safety r / detection R"]
        values = [f"{t:.2f} s", dtxt, f"{_fmt(run.r)} m / {_fmt(run.R)} m"]
        if run.goal_regions:
            labels.append("arrived")
            values.append(f"{int(np.count_nonzero(~run.active[k]))} / {run.n}")
        info = f"{run.cfg.dynamics}, {run.n} robots, seed {run.cfg.seed}   grid {_fmt(self.grid_step)} m"
        if self._speed is not None and abs(self._speed - 1) > 1e-6:
            info += f"   {self._speed:.3g}x speed"
        key = "diamond: goal   dot: start\ndisc round robot: safety r"
        if self.show_detection:
            key += "\nfaint disc: detection R"
        if run.goal_regions:
            key += "\npale disc: goal region\nfaded robot: arrived"
        return "\n".join(labels), "\n".join(values), key, info

    def render(self, t: float, full_trail: bool = False) -> np.ndarray:
        """The frame at simulation time t (the last logged sample at or before t); a new array. full_trail: the
        whole path since the start instead of the fading trail (the video's last frame, its thumbnail)."""
        mj = self._mj
        k = self._set_state(float(t), full_trail)
        self._ctx.make_current()
        mj.mjv_updateScene(self.model, self.data, self._opt, None, self._cam, mj.mjtCatBit.mjCAT_ALL, self._scene)
        mj.mjr_render(self._rect, self._scene, self._con)
        self._label_ids(k)
        labels, values, key, info = self._text(float(t), k)
        for grid, a, b in (
            (mj.mjtGridPos.mjGRID_TOPLEFT, labels, values),
            (mj.mjtGridPos.mjGRID_TOPRIGHT, key, ""),
            (mj.mjtGridPos.mjGRID_BOTTOMLEFT, info, ""),
        ):
            # MuJoCo's box is translucent: on the light floor one leaves grey labels on mid-grey; each further pass
            # darkens the same box (same layout, text redrawn in place)
            for _ in range(HUD_PASSES):
                mj.mjr_overlay(mj.mjtFont.mjFONT_NORMAL, grid, self._rect, a, b, self._con)
        mj.mjr_readPixels(self._buf, None, self._rect, self._con)
        return self._buf[::-1].copy()

    def _label_ids(self, k: int) -> None:
        """Each robot's index beside it (up to MAX_ID_LABELS robots), in a darker shade of its colour."""
        run = self.run
        if run.n > MAX_ID_LABELS:
            return
        mj = self._mj
        (cx, cy), vh = self.view
        vw = vh * self.width / self.height
        p = run.positions[k]
        off = 0.6 * run.r + 4 * self.metres_per_pixel  # beside the safety disc
        x = 0.5 + (p[:, 0] + off - cx) / vw
        y = 0.5 + (p[:, 1] + off - cy) / vh
        dark = 0.55 * self.colors
        for i in range(run.n):
            if 0 <= x[i] <= 0.98 and 0 <= y[i] <= 0.97:
                mj.mjr_text(mj.mjtFont.mjFONT_NORMAL, str(i), self._con, float(x[i]), float(y[i]), *map(float, dark[i]))

    def close(self) -> None:
        if getattr(self, "_con", None) is not None:
            self._ctx.make_current()
            self._con.free()
            self._con = None
        if getattr(self, "_ctx", None) is not None:
            self._ctx.free()
            self._ctx = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass


def render_video(
    source,
    out_path: str | Path,
    width: int = 1280,
    height: int = 720,
    fps: float = 30,
    video_seconds: float | None = None,
    show_detection: bool = False,
    progress: bool | None = None,
    shadows: bool = False,
    trail_seconds: float | None = None,
    antialias: bool = False,
    crf: int = 20,
) -> Path:
    """Write an H.264 MP4 of a recorded run, seen from above; returns the path written.

    source: a run directory (summary.json, config.toml, log.npz, model.xml) or an EpisodeResult.
    The video has round(video_seconds * fps) frames spread evenly over the logged time up to shortly after the
    robots stop moving (:func:`quiet_end`), each showing the last logged state at or before its time (default
    video_seconds: real time up to 20 s, else a 20 s time-lapse); the last frame shows every robot's whole path.
    progress: tqdm bar (default: when stderr is a terminal). crf: x264 quality
    (lower is better, 18-28 sensible). Raises RenderError when no OpenGL backend works.
    """
    import imageio.v2 as imageio

    check_video_size(width, height, fps, video_seconds)
    out_path = Path(out_path)
    if out_path.is_symlink() or out_path.is_dir() or (out_path.exists() and mp4_problem(out_path)):
        raise ConfigError(
            f"out: {out_path} exists and is not an MP4 video, expected a new file name (or a video to replace)"
        )  # never write a video over someone's file
    out_path.parent.mkdir(parents=True, exist_ok=True)
    with ReplayRenderer(
        source,
        width,
        height,
        show_detection=show_detection,
        shadows=shadows,
        trail_seconds=trail_seconds,
        antialias=antialias,
    ) as rr:
        t_end = quiet_end(rr.run.time, rr.run.positions, rr.run.active)
        times = frame_times(rr.run.time, fps, video_seconds, t_end)
        span = float(times[-1] - rr.run.time[0])
        rr._speed = span / (len(times) / fps) if span > 0 else 1.0
        if progress is None:
            progress = sys.stderr.isatty()
        from tqdm import tqdm

        bar = tqdm(total=len(times), unit="frame", desc=f"video {out_path.name}", disable=not progress, leave=False)
        # written under a temporary name, checked (the encoder closed cleanly, the MP4's boxes tile the file and
        # include the moov index), then renamed: a full disk never leaves a video.mp4 that does not play
        part = partial_name(out_path)
        try:
            writer = imageio.get_writer(
                str(part),
                format="FFMPEG",
                mode="I",
                fps=fps,
                codec="libx264",
                quality=None,
                pixelformat="yuv420p",
                macro_block_size=2,
                ffmpeg_log_level="error",
                output_params=["-preset", "veryfast", "-crf", str(int(crf)), "-movflags", "+faststart"],
            )
        except Exception as exc:
            raise RenderError(
                f"cannot start the H.264 encoder for {out_path} ({exc}); expected imageio-ffmpeg "
                "installed (pip install imageio-ffmpeg)"
            ) from None
        try:
            with atomic_path(out_path, check=mp4_problem) as tmp:
                assert tmp == part
                with writer:
                    for j, t in enumerate(times):
                        writer.append_data(rr.render(t, full_trail=j == len(times) - 1))
                        bar.update(1)
        finally:
            bar.close()
            part.unlink(missing_ok=True)
    return out_path
