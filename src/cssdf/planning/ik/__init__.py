"""Pose goals: collision-aware inverse kinematics on the field (``cssdf.ik``, planning/ik/solver.py)."""

from .result import IKResult as IKResult
from .solver import ik as ik
from .target import Target as Target
from .target import as_target as as_target

__all__ = ["IKResult", "Target", "as_target", "ik"]
