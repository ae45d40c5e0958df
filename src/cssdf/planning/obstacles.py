"""What every planning call on one robot and one cloud shares, built once and kept: the exact checker
of a robot (``exact_checker``) and the proximity structure of the last cloud (``cloud_proximity``)."""

from __future__ import annotations

import weakref

import numpy as np

from .._arrays import real_array
from ..errors import PointDimensionError
from ..geometry.checker import ExactChecker
from ..geometry.proximity import CloudProximity

_CHECKERS: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()  # robot -> its checker, while it lives
_LAST: list = []  # the last cloud's proximity structure: a planner asked again on the same cloud reuses it


def exact_checker(robot) -> ExactChecker:
    """The robot's ``ExactChecker`` (its meshes' hulls are built once per robot)."""
    if robot not in _CHECKERS:
        _CHECKERS[robot] = ExactChecker(robot)
    return _CHECKERS[robot]


def cloud_proximity(points, dim: int) -> CloudProximity:
    """The cloud's ``CloudProximity`` (geometry/proximity.py; rows with NaN or inf dropped with an
    ``InputWarning``), reused while the same cloud comes back; a changed cloud (any byte) gets a new one.
    ``points``: None or ``(N, dim)``."""
    if points is None:
        return CloudProximity(np.zeros((0, dim)))
    arr = real_array(points, "points", f"an (N, {dim}) array of points", keep_float32=True)
    if arr.ndim != 2 or arr.shape[1] != dim:
        raise PointDimensionError(f"points must have shape (N, {dim}), got {arr.shape}")
    if _LAST and _LAST[0].matches(arr):
        return _LAST[0]
    prox = CloudProximity(arr)
    _LAST[:] = [prox]
    return prox


def forget_cloud() -> None:
    """Drop the kept structure of the last cloud (what a timing that must include its build calls)."""
    _LAST.clear()
