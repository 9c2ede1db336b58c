"""Robot types: one module per type (integrator, unicycle), each a :class:`RobotType` in the registry.

A new type is one file of the user's: a :class:`RobotType` (f, g, MJCF file, defaults ...) named by
``dynamics = "mypkg.myrobot:ROBOT"`` or registered with :func:`register_robot`; see CONTRIBUTING.md.
"""

from . import integrator, unicycle  # noqa: F401  (register the built-ins)
from .registry import KERNEL_MODELS, MODELS_DIR, ROBOTS, RobotType, get_robot, register_robot

__all__ = ["RobotType", "ROBOTS", "register_robot", "get_robot", "KERNEL_MODELS", "MODELS_DIR"]
