"""Is a joint-space path collision-free? What every planner checks before it reports a success.

A path is the straight-line interpolation between consecutive waypoints ``(K, dof)``. ``verify_path``
samples each segment at ``resolution`` rad or finer (Euclidean joint-space distance between consecutive
states) and asks, in this order, whether every state is inside the joint limits, free of
self-collision, and free of the obstacles by the exact checker (the scene's primitives when a scene is
given, else the obstacle cloud against the robot's meshes). States are checked in order and in chunks,
so a bad path stops at its first bad chunk. The verdict is the exact checker's at the sampled states;
between them (at most ``resolution`` apart) the motion is not bounded by this function.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .._arrays import as_configurations, as_points
from ..errors import InvalidInputError, ShapeError

DEFAULT_RESOLUTION = 0.01  # rad between checked states
CHUNK = 512  # states per checker call


@dataclass(frozen=True)
class PathCheck:
    """``ok``; ``first_bad_segment``: the index k of the first segment (waypoints k -> k + 1; 0 for a
    one-waypoint path) with a bad state, -1 when ok; ``reason``: "" or one of "joint limits",
    "self-collision", "obstacle"; ``states_checked``: how many states the checker saw."""

    ok: bool
    first_bad_segment: int
    reason: str
    states_checked: int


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


def verify_path(checker, waypoints: Any, scene=None, points: Any = None, resolution: float = DEFAULT_RESOLUTION) -> PathCheck:
    """``checker``: an ``ExactChecker``; ``waypoints (K, dof)``; ``scene`` (a ``Scene``) or ``points (N,
    dim)`` (the obstacle cloud in the robot's base frame), or neither (limits and self-collision only)."""
    robot = checker.robot
    qt, kind = as_configurations(waypoints, robot.dof, "waypoints")
    if kind.squeeze:
        raise ShapeError(f"waypoints must have shape (K, {robot.dof}), got one configuration ({robot.dof},)")
    if isinstance(resolution, bool) or not isinstance(resolution, (int, float)) or not resolution > 0:
        raise InvalidInputError(f"resolution must be a number > 0 (rad), got {resolution!r}")
    if scene is not None and points is not None:
        raise InvalidInputError("give the obstacles as a scene or as points, not both")
    cloud = None if points is None else as_points(points, robot.workspace_dim)[0].double().numpy()
    states, segment = densify(qt.double().numpy(), float(resolution))
    for a in range(0, len(states), CHUNK):
        q, seg = states[a : a + CHUNK], segment[a : a + CHUNK]
        for reason, bad in (("joint limits", lambda x: ~np.asarray(robot.within_limits(x))),
                            ("self-collision", lambda x: np.asarray(checker.self_collision(x))),
                            ("obstacle", lambda x: _obstacle(checker, x, scene, cloud))):
            hit = np.flatnonzero(bad(q))
            if hit.size:
                return PathCheck(False, int(seg[hit[0]]), reason, a + int(hit[0]) + 1)
    return PathCheck(True, -1, "", len(states))


def _obstacle(checker, q: np.ndarray, scene, cloud: np.ndarray | None) -> np.ndarray:
    if scene is not None:
        return np.asarray(checker.scene_collision(q, scene))
    if cloud is not None and len(cloud):
        return np.asarray(checker.points_collision(q, cloud))
    return np.zeros(len(q), dtype=bool)
