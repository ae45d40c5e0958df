"""cssdf: learned configuration-space signed distance fields for safe robot motion."""

from . import errors as errors
from .robots.registry import load_robot as load_robot
from .robots.registry import robot_names as robot_names
from .robots.robot import Robot as Robot

__version__ = "0.1.0"

__all__ = ["Robot", "errors", "load_robot", "robot_names", "__version__"]
