"""What the viewer reads off the field at one configuration: eq. 4 over the cloud with its deciding point
and gradient, eq. 3 per point (for the colours), the self term and the joint limits' margin.

Per-point values are asked only where they can matter: the field's reach filter (``candidates``) keeps
the points that some sphere can bring within ``DISTANCE_RANGE`` of a contact; every other point is
coloured "beyond" without a network row (geometry decides there).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..field.distance_field import DistanceField
from ..field.result import SELF

DISTANCE_RANGE = 0.5  # rad: the colour scale's span (0: touching; beyond it one colour)


@dataclass(frozen=True)
class FieldReadout:
    """``distance`` (eq. 4 over the cloud and the self term, rad), ``index`` (the deciding point; -1: the
    self term or a joint limit decides), ``gradient (dof,)``, ``self_term`` (the field with no points, rad),
    ``limit_margin`` (rad to the nearest joint limit) and ``limit_joint`` (its name), ``point_distance (N,)``
    (eq. 3 per point, rad; +inf beyond ``DISTANCE_RANGE`` by the reach filter), ``asked`` (points the
    network was asked for the colours)."""

    distance: float
    index: int
    gradient: np.ndarray
    self_term: float
    limit_margin: float
    limit_joint: str
    point_distance: np.ndarray
    asked: int


def nearest_limit(robot, q: np.ndarray) -> tuple[float, str]:
    """``q (dof,)`` -> (rad to the nearest joint limit, that joint's name)."""
    lo, hi = robot.lower.numpy().astype(np.float64), robot.upper.numpy().astype(np.float64)
    margins = np.minimum(q - lo, hi - q)
    j = int(np.argmin(margins))
    return float(margins[j]), robot.joint_names[j]


def field_readout(
    field: DistanceField, q: np.ndarray, cloud: np.ndarray, extra: np.ndarray | None = None
) -> FieldReadout:
    """``q (dof,)``, ``cloud (N, dim)`` -> ``FieldReadout``; ``extra (M, dim)``: points the field's value
    and deciding point also count (an MPC step's camera points; ``index`` >= N is one of them), not coloured."""
    robot = field.robot
    q = np.asarray(q, np.float64).reshape(robot.dof)
    limit_margin, limit_joint = nearest_limit(robot, q)
    self_q = field.query(q)
    per_point = np.full(len(cloud), np.inf)
    asked = 0
    both = cloud if extra is None or not len(extra) else np.concatenate([cloud, np.asarray(extra, cloud.dtype)])
    full = field.query(q, both) if len(both) else self_q
    if len(cloud):
        cand = field.candidates(q[None], cloud, DISTANCE_RANGE)
        idx = np.unique(np.asarray(cand.index)[0])
        idx = idx[idx >= 0]
        if len(idx):
            per_point[idx] = np.asarray(field.pointwise(q, cloud[idx])).reshape(-1)
            asked = len(idx)
    index = int(full.index)
    return FieldReadout(
        distance=float(full.distance),
        index=index if index != SELF else -1,
        gradient=np.asarray(full.gradient, np.float64),
        self_term=float(self_q.distance),
        limit_margin=limit_margin,
        limit_joint=limit_joint,
        point_distance=per_point,
        asked=asked,
    )


def distance_colors(d: np.ndarray) -> np.ndarray:
    """``d (N,)`` rad -> ``(N, 3)`` uint8: dark red in collision, red -> yellow -> green over
    [0, DISTANCE_RANGE], grey beyond."""
    from matplotlib import colormaps  # matplotlib is a dependency; imported here for import time

    d = np.asarray(d, np.float64)
    x = np.clip(np.where(np.isfinite(d), d, DISTANCE_RANGE) / DISTANCE_RANGE, 0.0, 1.0)
    rgb = (colormaps["RdYlGn"](x)[:, :3] * 255).astype(np.uint8)
    rgb[d < 0] = (110, 0, 40)
    rgb[~np.isfinite(d) | (d > DISTANCE_RANGE)] = (170, 175, 180)
    return rgb
