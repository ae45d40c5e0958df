"""Safe motion planning on the field (docs/planning.md). ``verify`` is the last step of every planner: no
trajectory is returned as a success before the exact checker has seen every part of it."""

from ..robots.motion import MotionLimits as MotionLimits
from ..robots.motion import motion_limits as motion_limits
from .optimize import OptimizerConfig as OptimizerConfig
from .planner import methods as methods
from .planner import plan as plan
from .problems import make_problems as make_problems
from .result import PlanResult as PlanResult
from .rrt import RRTOptions as RRTOptions
from .verify import PathCheck as PathCheck
from .verify import verify_path as verify_path

__all__ = [
    "MotionLimits",
    "OptimizerConfig",
    "PathCheck",
    "PlanResult",
    "RRTOptions",
    "make_problems",
    "methods",
    "motion_limits",
    "plan",
    "verify_path",
]
