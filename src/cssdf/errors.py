"""Typed exceptions of cssdf.

Every error a user can provoke with bad input is one of these, raised as early as possible (in
constructors and at public boundaries) with a message that names the offending value. Each class also
derives from the matching builtin (``ValueError``, ``KeyError``, ``FileNotFoundError``) so that generic
handlers keep working.
"""

from __future__ import annotations


class CssdfError(Exception):
    """Base class of every error raised by cssdf."""


class InvalidInputError(CssdfError, ValueError):
    """An argument has the wrong type, shape or value."""


class NonFiniteInputError(InvalidInputError):
    """An array argument holds NaN or inf."""


class ShapeError(InvalidInputError):
    """An array argument has the wrong number of dimensions or the wrong size."""


class DofMismatchError(ShapeError):
    """A configuration array's last dimension is not the robot's number of joints."""


class PointDimensionError(ShapeError):
    """A point array's last dimension is not the robot's workspace dimension."""


class UnknownRobotError(CssdfError, KeyError):
    """A robot name that is neither registered nor a path to a URDF file."""

    def __str__(self) -> str:  # KeyError would otherwise quote the message
        return str(self.args[0]) if self.args else ""


class MissingFileError(CssdfError, FileNotFoundError):
    """A file that cssdf needs (URDF, SRDF, mesh, sphere file, scene) does not exist."""


class FileFormatError(CssdfError, ValueError):
    """A file exists but cannot be parsed or lacks a required field."""


class UnwritablePathError(CssdfError, OSError):
    """An output path that cannot be written (its parent is a file, or a folder without permission)."""


class BudgetWarning(UserWarning):
    """A build's time budget is too small for the data it needs (said as soon as it is known)."""


class RobotModelError(CssdfError, ValueError):
    """A robot description that cssdf cannot model (unsupported joint, unknown link, ...)."""


class RobotMismatchError(RobotModelError):
    """A file made for another robot (a trajectory, a problem set, a recording) given with this one; the
    message names both."""


class SphereFitError(CssdfError, RuntimeError):
    """Sphere fitting could not meet its coverage guarantee."""


class MissingDependencyError(CssdfError):
    """An optional dependency (an extra) is needed for this feature."""


class OracleSearchWarning(UserWarning):
    """The exact oracle's search verified no answer for some samples (they are NaN, and counted)."""


class UnknownBenchmarkError(CssdfError, KeyError):
    """A benchmark scene or problem-set name that is not shipped (the message lists those that are)."""

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else ""


class UnsatisfiableProblemsError(CssdfError, RuntimeError):
    """A problem generator drew its most draws without making the problems asked (queries that are almost
    never reachable without collision in the drawn scenes)."""


class InputWarning(UserWarning):
    """Input that cssdf repaired rather than refused, said once: e.g. cloud rows with NaN or inf, dropped."""


class EndpointError(InvalidInputError):
    """A planner's start or goal that no plan can begin or end at: outside the joint limits or in collision
    by the exact checker. ``which`` is "start" or "goal"; ``reason`` says which test it failed."""

    def __init__(self, which: str, reason: str) -> None:
        super().__init__(f"{which} is {reason}")
        self.which, self.reason = which, reason

    def __reduce__(self):  # picklable (a Ray task or a process pool hands errors back pickled)
        return (type(self), (self.which, self.reason))
