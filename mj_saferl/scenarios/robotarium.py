"""The Robotarium's home swap: its barrier-certificate example's goals on an ellipse, each robot going to the
antipodal point, with the Robotarium's physical numbers (``ROBOTARIUM``).

The examples ``rps/examples/barrier_certificates/{si,uni}_barriers.py`` of robotarium_python_simulator (v2.0.0)
place 2N points on the ellipse x = 1.0 cos th, y = 0.8 sin th at th = 2 pi (2k + 1) / (2N), k = 0 .. N - 1
and th + pi, and flip every robot between its point and the antipodal one each time all of them are within
0.03 m (the matrix 1-norm of the errors: the largest per-robot |dx| + |dy|) of their goals; N = 10 there.
This layout is one flip: robot k starts at its point, displaced uniformly within [-0.015, 0.015]^2 (inside the
example's 0.03 m arrival tolerance, so seeds differ), and goes to the antipodal point -p_k; unicycle headings
are drawn uniformly after it (the example's robots arrive from random poses). For even N the goals are the
starts of the opposite robots: N / 2 pairs swapping places through the centre.

Goals are 0.49-0.62 m apart at N = 10, inside R = 1: Assumption 2.4 does not hold, so the episode runs with
the AssumptionWarning (``strict_assumptions = true`` refuses it).
"""

from __future__ import annotations

import math

import numpy as np

from ..config import ConfigError
from .registry import register_scenario

ELLIPSE = (1.0, 0.8)  # m: semi-axes of the example's goal ellipse (its xybound)
SWAP_JITTER = 0.015  # m: starts within the example's 0.03 m flip tolerance of their points

# The Robotarium's physical numbers (rps/robotarium_abc.py: ARobotarium), as Config fields:
ROBOT_DIAMETER = 0.11  # m: ROBOT_DIAMETER (our hull disc of radius r / 2)
MAX_LINEAR_VELOCITY = 0.2  # m/s: MAX_LINEAR_VELOCITY
WHEEL_RADIUS, BASE_LENGTH = 0.016, 0.11  # m
# turn rate with both wheels at MAX_WHEEL_VELOCITY = 0.2 / 0.016 rad/s, opposite: 2 * 0.2 / 0.11 = 3.64 rad/s
MAX_ANGULAR_VELOCITY = 2.0 * (WHEEL_RADIUS / ROBOT_DIAMETER) * (MAX_LINEAR_VELOCITY / WHEEL_RADIUS)
BOUNDARIES = (1.6, 1.0)  # m: half sizes of the 3.2 m x 2 m arena (BOUNDARIES = [-1.6, 1.6, -1.0, 1.0])

ROBOTARIUM = {
    "scenario": "robotarium-swap",
    "robots": 10,
    "safety_distance": ROBOT_DIAMETER,
    "vmax": MAX_LINEAR_VELOCITY,
    "turn_rate_max": MAX_ANGULAR_VELOCITY,  # unicycles only
    "arena": list(BOUNDARIES),
    "goal_radius": 0.05,  # unicycles leave the scene within 5 cm of the goal (integrators: reach_tolerance 5 cm)
    "duration": 60.0,
    "end_when_reached": True,
}


def points(n: int) -> np.ndarray:
    """The example's first N points on the ellipse (N, 2): th = 2 pi (2k + 1) / (2N)."""
    th = 2 * np.pi * (2 * np.arange(n) + 1) / (2 * n)
    return np.column_stack([ELLIPSE[0] * np.cos(th), ELLIPSE[1] * np.sin(th)])


def check(cfg) -> None:
    """Refuse N whose jittered starts could come within r of each other (N > 32 at r = 0.11 m)."""
    p = points(max(cfg.robots, 2))
    gap = float(np.min(np.linalg.norm(p - np.roll(p, 1, axis=0), axis=1)))
    need = cfg.safety_distance + 2 * math.sqrt(2) * SWAP_JITTER
    if cfg.robots > 1 and gap <= need:
        raise ConfigError(
            f"robots: got {cfg.robots}, whose points on the {ELLIPSE[0]:g} x {ELLIPSE[1]:g} m ellipse are "
            f"{gap:.3g} m apart, expected > r + the start jitter = {need:.3g} m (fewer robots)"
        )


@register_scenario(
    "robotarium-swap",
    "the Robotarium's barrier example: points on a 1 x 0.8 m ellipse, each robot to the antipodal one",
    version=1,
    check=check,
)
def layout(cfg, rng):
    p = points(cfg.robots)
    return p + rng.uniform(-SWAP_JITTER, SWAP_JITTER, size=p.shape), -p, None
