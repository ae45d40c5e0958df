"""cssdf: learned configuration-space signed distance fields for safe robot motion."""

from ._version import __version__ as __version__

from . import _numba_cache  # noqa: F401  (first: keys the compiled-kernel cache by the kernels' source)
from . import errors as errors
from . import planning as planning
from .field.distance_field import DistanceField as DistanceField
from .field.pretrained import load_field as load_field
from .field.result import FieldQuery as FieldQuery
from .control.config import MPCConfig as MPCConfig
from .control.mpc import SafeMPC as SafeMPC
from .geometry.checker import ExactChecker as ExactChecker
from .planning.ik.result import IKResult as IKResult
from .planning.ik.solver import ik as ik
from .planning.optimize import OptimizerConfig as OptimizerConfig
from .planning.planner import plan as plan
from .planning.result import PlanResult as PlanResult
from .planning.rrt import RRTOptions as RRTOptions
from .robots.registry import load_robot as load_robot
from .robots.registry import robot_names as robot_names
from .robots.robot import Robot as Robot
from .scenes.problem import Problem as Problem
from .scenes.problem import load_problems as load_problems
from .scenes.primitives import Pose as Pose
from .scenes.scene import Scene as Scene


def view(target="panda", **kwargs):
    """A running browser viewer of a field, robot or name (``cssdf.viewer.view``: scene, cloud, q,
    trajectory, episode, port); needs the ``view`` extra. ``viewer.url`` to open, ``viewer.close()``."""
    from .viewer import view as _view  # lazy: import time (viser, the view extra, loads only to view)

    return _view(target, **kwargs)


__all__ = [
    "DistanceField",
    "ExactChecker",
    "FieldQuery",
    "ik",
    "IKResult",
    "load_field",
    "OptimizerConfig",
    "plan",
    "PlanResult",
    "Pose",
    "Problem",
    "Robot",
    "RRTOptions",
    "MPCConfig",
    "SafeMPC",
    "Scene",
    "errors",
    "load_problems",
    "load_robot",
    "robot_names",
    "view",
    "__version__",
]
