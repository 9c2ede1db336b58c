"""The unicycle of Section IV-B in z = (x, y, cos th, sin th), u = (forward speed, turn rate): x/y slide
joints and a yaw hinge, driven along the heading; arriving robots leave the scene."""

from ..core.dynamics import UNICYCLE
from .registry import DEFAULT_METHOD, DEFAULT_SPEED_LIMIT, DEFAULT_TURN_RATE_LIMIT, RobotType, register_robot

ROBOT = register_robot(
    RobotType(
        name="unicycle",
        dynamics=UNICYCLE,
        file="unicycle.xml",
        joints=("x", "y", "yaw"),
        actuators=("vx", "vy", "turn"),
        drive="unicycle",
        kernel_model="unicycle",
        # Section IV-B: F = 0.1 and W^(0) ~ N(0, 0.1^2)
        # learning: more extrapolation states (still one per control step) and a higher gain fit the 10 weights
        # better (docs/learning.md: J/J_opt median 1.14 / 1.13 vs 1.60 with the integrator's 8 states, gain 8)
        # bounded by default: the saturation-aware critic and the guard at 1 m/s and 4 rad/s (it sets its own W^(0),
        # alpha, learning law..., methods.CRITIC_SAT_DEFAULTS, over the values below; the paper's unbounded critic:
        # preset paper-unicycle)
        defaults={
            "method": DEFAULT_METHOD,
            "vmax": DEFAULT_SPEED_LIMIT,
            "turn_rate_max": DEFAULT_TURN_RATE_LIMIT,
            "F": 0.1,
            "weight_init_std": 0.1,
            "stabiliser_margin": 0.0,
            "duration": 100.0,
            "log_interval": 0.02,
            "extrapolation_points": 32,
            "extrapolation_gain": 16.0,
        },
        guard="unicycle",
        removes_at_goal=True,
        render={"heading_marker": True},
        description="unicycle in (x, y, cos th, sin th) (Section IV-B)",
    )
)
