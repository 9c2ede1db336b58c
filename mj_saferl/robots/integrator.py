"""The single integrator z' = u (the paper's Section IV-A): velocity-servoed x and y slide joints."""

from ..core.dynamics import INTEGRATOR
from .registry import DEFAULT_METHOD, DEFAULT_SPEED_LIMIT, RobotType, register_robot

ROBOT = register_robot(
    RobotType(
        name="integrator",
        dynamics=INTEGRATOR,
        file="integrator.xml",
        joints=("x", "y"),
        actuators=("vx", "vy"),
        kernel_model="integrator",
        # bounded by default: the saturation-aware critic and the guard at 1 m/s (the paper's unbounded critic:
        # preset paper-integrator)
        defaults={"method": DEFAULT_METHOD, "vmax": DEFAULT_SPEED_LIMIT},
        guard="integrator",
        removes_at_goal=False,
        render={"heading_marker": False},
        description="single integrator z' = u (Section IV-A)",
    )
)
