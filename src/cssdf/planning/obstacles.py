"""What every planning call on one robot and one cloud shares, built once and kept: the exact checker
of a robot (``exact_checker``) and the proximity structure of the last cloud (``cloud_proximity``)."""

from __future__ import annotations

import weakref

import numpy as np

from .._arrays import real_array
from ..errors import PointDimensionError
from ..geometry.checker import ExactChecker
from ..geometry.proximity import CELL, CloudProximity

_CHECKERS: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()  # robot -> its checker, while it lives
_LAST: list = []  # (structure, cell) of the last cloud: a planner asked again on the same cloud reuses it


def exact_checker(robot) -> ExactChecker:
    """The robot's ``ExactChecker`` (its meshes' hulls are built once per robot)."""
    if robot not in _CHECKERS:
        _CHECKERS[robot] = ExactChecker(robot)
    return _CHECKERS[robot]


def planning_cell(robot) -> float:
    """The proximity structure's cell edge (m) for ``robot``'s planners: half its median sphere radius, at
    least ``CELL``. The answers do not depend on it (exact below the asked threshold); the search's cost
    does: planar2's 0.2 m spheres among points 0.1 m apart, at 0.1 m cells instead of 4 cm, plan its
    first 30 experiment problems in 11.2 instead of 17.8 ms median (sampling) and 56 instead of 79 ms
    (safe-opt), the same paths (0.2 m: 13.9 / 64 ms). The Panda's and the UR5's stay at ``CELL``."""
    return max(CELL, 0.5 * float(np.median(robot.sphere_radius.numpy())))


def cloud_proximity(points, dim: int, cell: float = CELL) -> CloudProximity:
    """The cloud's ``CloudProximity`` with cells of ``cell`` (m; geometry/proximity.py; rows with NaN or inf
    dropped with an ``InputWarning``), reused while the same cloud comes back at the same cell; a changed
    cloud (any byte) gets a new one. ``points``: None or ``(N, dim)``."""
    if points is None:
        return CloudProximity(np.zeros((0, dim)), cell)
    arr = real_array(points, "points", f"an (N, {dim}) array of points", keep_float32=True)
    if arr.ndim != 2 or arr.shape[1] != dim:
        raise PointDimensionError(f"points must have shape (N, {dim}), got {arr.shape}")
    if _LAST and _LAST[1] == cell and _LAST[0].matches(arr):
        return _LAST[0]
    prox = CloudProximity(arr, cell)
    _LAST[:] = [prox, cell]
    return prox


def forget_cloud() -> None:
    """Drop the kept structure of the last cloud (what a timing that must include its build calls)."""
    _LAST.clear()
