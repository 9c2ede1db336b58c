"""The unicycle of Section IV-B in z = (x, y, cos th, sin th), u = (forward speed, turn rate): x/y slide
joints and a yaw hinge, driven along the heading; arriving robots leave the scene."""
from ..core.dynamics import UNICYCLE
from .registry import RobotType, register_robot

ROBOT = register_robot(RobotType(
    name="unicycle", dynamics=UNICYCLE, file="unicycle.xml", joints=("x", "y", "yaw"),
    actuators=("vx", "vy", "turn"), drive="unicycle", kernel_model="unicycle",
    # Section IV-B: F = 0.1 and W^(0) ~ N(0, 0.1^2)
    defaults={"F": 0.1, "weight_init_std": 0.1, "stabiliser_margin": 0.0, "duration": 100.0, "log_interval": 0.02},
    guard="unicycle", removes_at_goal=True, render={"heading_marker": True},
    description="unicycle in (x, y, cos th, sin th) (Section IV-B)"))
