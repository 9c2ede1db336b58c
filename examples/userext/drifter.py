"""A robot type: a single integrator in a constant current, z' = c + u (f = c, g = I) (1).

The whole robot type is this file and its MJCF file: ``dynamics = "userext.drifter:ROBOT"``. It runs on the
kernel's generic path ((22)/(23), the stabiliser and (21) on this f and g; physics, audit, logging compiled).
"""

from pathlib import Path

import numpy as np

from mj_saferl.core.dynamics import Dynamics
from mj_saferl.robots import RobotType

CURRENT = np.array([0.2, -0.1])  # m/s, the current c


def f(z: np.ndarray) -> np.ndarray:
    """f(z) = c, (N, 2)."""
    return np.broadcast_to(CURRENT, z.shape).copy()


def g(z: np.ndarray) -> np.ndarray:
    """g(z) = I, (N, 2, 2)."""
    return np.broadcast_to(np.eye(2), (len(z), 2, 2))


ROBOT = RobotType(
    name="drifter",
    dynamics=Dynamics("drifter", n=2, m=2, input_names=("v_x", "v_y"), f=f, g=g),
    file=str(Path(__file__).with_name("drifter.xml")),  # slide joints x, y; velocity servos vx, vy; hull
    joints=("x", "y"),
    actuators=("vx", "vy"),
    defaults={"alpha": 5.0},  # Config values of this type (below presets and files)
    guard=None,  # the safety guard does not model the current
    render={"heading_marker": False},
    description="single integrator in a constant current",
)
