"""Safe motion planning on the field. ``verify`` is the last step of every planner: no trajectory is
returned as a success before the exact checker has seen every part of it."""

from .verify import PathCheck as PathCheck
from .verify import verify_path as verify_path

__all__ = ["PathCheck", "verify_path"]
