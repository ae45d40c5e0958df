"""A pose target as users write it, read into one form: ``Target(position (3,), rotation (3, 3) | None)``.

Accepted (``as_target``): a ``cssdf.Pose``; a 4x4 homogeneous matrix; 7 numbers ``x y z qx qy qz qw``
(the quaternion in ROS / MoveIt order, xyzw); a position alone (3 numbers, or 2 for a planar robot:
the orientation is free). Everything in the robot's base frame.

A quaternion that is not of unit norm is normalised with an ``InputWarning`` when its norm is within
``QUATERNION_SLACK`` of 1 (a quaternion typed to three or four digits is off by ~1e-4: refusing it would
only make the user type it again), and refused beyond (a norm of 0.5 or 2 is a different mistake: a
wrong order, a missing component). A 4x4 matrix must hold a rotation to 1e-6 (it is not re-orthogonalised:
whatever made it has a bug the user wants to see).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from ..._arrays import real_array
from ...errors import InputWarning, InvalidInputError, NonFiniteInputError, ShapeError
from ...scenes.primitives import Pose

QUATERNION_SLACK = 0.05
ROTATION_TOL = 1e-6


@dataclass(frozen=True)
class Target:
    """``position (3,)`` (m; z = 0 for a planar robot) and ``rotation (3, 3)``, or None (position only)."""

    position: np.ndarray
    rotation: np.ndarray | None

    @property
    def matrix(self) -> np.ndarray:
        """``(4, 4)``: the pose (identity rotation for a position-only target)."""
        T = np.eye(4)
        T[:3, 3] = self.position
        if self.rotation is not None:
            T[:3, :3] = self.rotation
        return T


def quaternion_xyzw_matrix(qxyzw: np.ndarray, name: str = "quaternion") -> np.ndarray:
    """A unit quaternion ``(4,)`` xyzw as a rotation matrix (module doc: normalised, or refused)."""
    n = float(np.linalg.norm(qxyzw))
    if not abs(n - 1.0) <= QUATERNION_SLACK:
        raise InvalidInputError(
            f"{name} {qxyzw.tolist()} has norm {n:.4g}: a unit quaternion x y z w is expected "
            f"(norms within {QUATERNION_SLACK} of 1 are normalised)"
        )
    if abs(n - 1.0) > 1e-6:
        warnings.warn(f"{name} {qxyzw.tolist()} has norm {n:.6f}: normalised", InputWarning, stacklevel=3)
    x, y, z, w = qxyzw / n
    return Pose.from_xyzw(np.zeros(3), [x, y, z, w]).rotation


def as_target(target, workspace_dim: int) -> Target:
    """``target`` (module doc) -> ``Target``; typed errors for NaN, wrong shapes, non-rotations."""
    what = "a cssdf.Pose, a 4x4 pose, x y z qx qy qz qw, or a position"
    if isinstance(target, Pose):
        p, R = np.asarray(target.position, np.float64), np.asarray(target.rotation, np.float64)
        if p.shape != (3,) or R.shape != (3, 3):
            raise ShapeError(f"target Pose needs position (3,) and rotation (3, 3), got {p.shape} and {R.shape}")
        if not (np.isfinite(p).all() and np.isfinite(R).all()):
            raise NonFiniteInputError(f"target pose holds NaN or inf: position {p}, rotation {R.tolist()}")
        _check_rotation(R)
        return _dimensioned(Target(p, R), workspace_dim)
    a = real_array(target, "target", what)
    if not np.isfinite(a).all():
        raise NonFiniteInputError(f"target holds NaN or inf: {a.tolist()}")
    if a.shape == (4, 4):
        if np.abs(a[3] - [0.0, 0.0, 0.0, 1.0]).max() > 1e-9:
            raise InvalidInputError(f"target 4x4 pose must have last row 0 0 0 1, got {a[3].tolist()}")
        _check_rotation(a[:3, :3])
        return _dimensioned(Target(a[:3, 3].copy(), a[:3, :3].copy()), workspace_dim)
    if a.shape == (7,):
        return _dimensioned(Target(a[:3].copy(), quaternion_xyzw_matrix(a[3:], "target quaternion")), workspace_dim)
    if a.shape == (workspace_dim,):
        return Target(np.concatenate([a, np.zeros(3 - workspace_dim)]), None)
    raise ShapeError(
        f"target must be {what} ({workspace_dim} numbers for a position alone), got an array of shape {a.shape}"
    )


def _check_rotation(R: np.ndarray) -> None:
    err = float(np.abs(R.T @ R - np.eye(3)).max())
    if err > ROTATION_TOL or np.linalg.det(R) < 0:
        raise InvalidInputError(
            f"target rotation is not a rotation matrix (|R^T R - I| = {err:.2g}, det {np.linalg.det(R):+.4f})"
        )


def _dimensioned(t: Target, workspace_dim: int) -> Target:
    if workspace_dim == 2:
        raise InvalidInputError(
            "a planar robot's target is its tool frame's position (x, y): its orientation is the joints' sum "
            "and is not asked for"
        )
    return t
