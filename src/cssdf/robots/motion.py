"""Joint-space motion: the velocity and acceleration limits a trajectory must respect, and ``densify``
(a straight-line joint-space path as states at most a resolution apart), which planners, controllers and
the checks of both use.

URDF robots: the velocity limits of the URDF (pinocchio's ``velocityLimit``); URDFs carry no acceleration
limits, so those come from ``ACCELERATION`` by robot name (the Panda's are Franka's datasheet values)
or ``DEFAULT_ACCELERATION_FACTOR`` times the velocity limit. planar2 (analytic, no URDF):
``PLANAR_VELOCITY`` and ``PLANAR_ACCELERATION`` for both joints -- our choice, the paper gives none.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

PLANAR_VELOCITY = 2.0  # rad/s
PLANAR_ACCELERATION = 4.0  # rad/s^2
ACCELERATION = {"panda": (15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0)}  # rad/s^2, Franka datasheet
DEFAULT_ACCELERATION_FACTOR = 2.0  # 1/s: a joint reaches its velocity limit in half a second


class MotionLimits(NamedTuple):
    """Per-joint bounds, all ``(dof,)`` float64: positions ``lower``/``upper`` (rad), ``velocity``
    (rad/s) and ``acceleration`` (rad/s^2), symmetric about zero."""

    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray


def motion_limits(robot) -> MotionLimits:
    lower, upper = robot.lower.double().numpy(), robot.upper.double().numpy()
    um = robot.urdf_model
    if um is None:
        vel = np.full(robot.dof, PLANAR_VELOCITY)
        acc = np.full(robot.dof, PLANAR_ACCELERATION)
    else:
        vel = np.asarray(um.model.velocityLimit, dtype=np.float64).copy()
        vel = np.where(vel > 0, vel, PLANAR_VELOCITY)  # a URDF without a velocity limit
        acc = np.asarray(ACCELERATION.get(robot.name, DEFAULT_ACCELERATION_FACTOR * vel), dtype=np.float64)
    return MotionLimits(lower, upper, vel, acc)


def densify(waypoints: np.ndarray, resolution: float) -> tuple[np.ndarray, np.ndarray]:
    """``states (M, dof)`` along the path, consecutive ones at most ``resolution`` apart, waypoints
    included, and ``segment (M,)``: the segment each state lies on (its end waypoint counts to it)."""
    K = len(waypoints)
    if K == 1:
        return waypoints.copy(), np.zeros(1, dtype=np.int64)
    steps = np.maximum(1, np.ceil(np.linalg.norm(np.diff(waypoints, axis=0), axis=1) / resolution).astype(np.int64))
    seg = np.repeat(np.arange(K - 1), steps)
    start = np.concatenate([[0], np.cumsum(steps)[:-1]])
    t = (np.arange(len(seg)) - np.repeat(start, steps) + 1) / np.repeat(steps, steps)  # in (0, 1]
    states = waypoints[seg] + t[:, None] * (waypoints[seg + 1] - waypoints[seg])
    return np.concatenate([waypoints[:1], states]), np.concatenate([[0], seg])
