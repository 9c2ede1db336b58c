"""The single integrator z' = u (the paper's Section IV-A): velocity-servoed x and y slide joints."""

from ..core.dynamics import INTEGRATOR
from .registry import RobotType, register_robot

ROBOT = register_robot(
    RobotType(
        name="integrator",
        dynamics=INTEGRATOR,
        file="integrator.xml",
        joints=("x", "y"),
        actuators=("vx", "vy"),
        kernel_model="integrator",
        defaults={},
        guard="integrator",
        removes_at_goal=False,
        render={"heading_marker": False},
        description="single integrator z' = u (Section IV-A)",
    )
)
