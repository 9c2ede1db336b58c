"""What the velocity-planning baselines (:mod:`~mj_saferl.methods.orca`, :mod:`~mj_saferl.methods.cbf`) share.

Both plan a velocity for a single-integrator point per robot:

* Goal seeking: :func:`goal_velocity`, u = -k (p - goal) saturated to ||u|| <= vmax.
* Safety disc: a robot's hull has radius r/2; each planned point gets radius
  ``r/2 + l + buffer``. ``buffer = vmax (2 tau + dt)`` (tau = the robot file's m / kv, the 5 ms velocity servo of
  the shipped models) covers what the single-integrator model leaves out: a first-order servo puts
  the robot at most tau ||v(t) - v(0)|| <= 2 tau vmax off the path of its commands, plus one control
  period of motion on a held command. At vmax = 1 m/s, dt = 2 ms: 1.2 cm per robot, so pairs keep
  their planned centres r + 2.4 cm apart.
* Unicycles (Robotarium ``si_to_uni_dyn``): the planner drives the look-ahead point
  p_l = p + l (cos th, sin th), l = the method option ``si_projection``. For that point the unicycle is an
  exact single integrator: p_l' = v (cos th, sin th) + l w (-sin th, cos th), inverted by
  v = cos th px' + sin th py', w = (-sin th px' + cos th py') / l (:func:`si_to_unicycle`). The hull
  centre is within l of p_l, hence the l in the radius. The limits vmax, turn_rate_max are met by
  scaling (v, w) by one common factor, which keeps the direction of p_l' (a CBF's half-planes
  contain 0, so a shortened velocity still satisfies them; clipping w alone would bend it). With
  l >= vmax / turn_rate_max no scaling ever happens (||p_l'|| <= vmax gives |w| <= vmax / l).
  Inactive (arrived, removed) robots are ignored.

Options (the ``[method]`` table): :class:`PlannerOptions`, extended by each method's own dataclass.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import MethodSetup, check_range


@dataclass(frozen=True)
class PlannerOptions:
    """Options of every velocity-planning baseline."""

    si_projection: float = 0.05  # unicycles: look-ahead distance l of the si -> unicycle map, m

    def __post_init__(self):
        from ..config import MAX_LENGTH

        check_range(self, "si_projection", 0.0, MAX_LENGTH, "m")


def goal_velocity(points: np.ndarray, goals: np.ndarray, gain: float, vmax: float) -> np.ndarray:
    """-gain (points - goals) (N, 2), scaled down to speed <= vmax where longer."""
    u = gain * (goals - points)
    speed = np.sqrt(np.einsum("ij,ij->i", u, u))
    return u * np.minimum(1.0, vmax / np.maximum(speed, 1e-300))[:, None]


def si_to_unicycle(
    dp: np.ndarray, headings: np.ndarray, l: float, vmax: float, turn_rate_max: float | None
) -> np.ndarray:
    """(forward speed, turn rate) (N, 2) that move p + l (cos th, sin th) with velocity dp (N, 2);
    rows scaled (whole, keeping the direction of dp) to |v| <= vmax and |w| <= turn_rate_max."""
    c, s = np.cos(headings), np.sin(headings)
    v = c * dp[:, 0] + s * dp[:, 1]
    w = (c * dp[:, 1] - s * dp[:, 0]) / l
    scale = np.minimum(1.0, vmax / np.maximum(np.abs(v), 1e-300))
    if turn_rate_max is not None:
        scale = np.minimum(scale, turn_rate_max / np.maximum(np.abs(w), 1e-300))
    return np.column_stack([v * scale, w * scale])


class PointPlanner:
    """Shared part: planned points (p or p_l), their velocities, and the map back to u."""

    Options: type = PlannerOptions

    def __init__(self, setup: MethodSetup):
        if setup.vmax is None:
            raise ValueError("vmax: got None, expected a speed limit in m/s for this method")
        from ..robots import get_robot

        self.options = setup.options if setup.options is not None else self.Options()
        self.unicycle = get_robot(setup.dynamics).drive == "unicycle"  # plans for p + l (cos th, sin th)
        self.l = float(self.options.si_projection) if self.unicycle else 0.0
        self.goals = np.asarray(setup.goals, dtype=float)
        self.vmax, self.turn_rate_max = float(setup.vmax), setup.turn_rate_max
        self.R, self.dt = float(setup.R), float(setup.dt)
        tau = get_robot(setup.dynamics).servo_lag(getattr(setup.config, "robot_file", None))  # m / kv of the model
        self.buffer = self.vmax * (2 * tau + self.dt)
        self.radius = setup.r / 2 + self.l + self.buffer  # per robot, around the planned point
        self.obstacles = tuple(setup.obstacles)
        if self.obstacles:
            from ..core.obstacles import pack
            from ..scenarios import obstacle_safety_distance

            self.packed = pack(self.obstacles, obstacle_safety_distance(setup.config), self.R)
        self.calls = 0
        self._last = None  # (t, headings) of the previous call: the unicycle's turn rate

    def control(self, t, positions, headings, velocities, active):
        self.calls += 1
        p, vel = np.asarray(positions, dtype=float), np.asarray(velocities, dtype=float)
        active = np.asarray(active, dtype=bool)
        if not self.unicycle:
            return self._plan(p, vel, active)
        th = np.asarray(headings, dtype=float)
        c, s = np.cos(th), np.sin(th)
        w = np.zeros(len(th))
        if self._last is not None and t > self._last[0]:
            w = np.angle(np.exp(1j * (th - self._last[1]))) / (t - self._last[0])
        self._last = (t, th.copy())
        lat = np.column_stack([-s, c])
        dp = self._plan(p + self.l * np.column_stack([c, s]), vel + (self.l * w)[:, None] * lat, active)
        return si_to_unicycle(dp, th, self.l, self.vmax, self.turn_rate_max)

    def _plan(self, points, velocities, active) -> np.ndarray:
        raise NotImplementedError

    def summary(self) -> dict:
        return {
            "calls": self.calls,
            "agent_radius": self.radius,
            "buffer": self.buffer,
            "si_projection": self.l if self.unicycle else None,
        }
