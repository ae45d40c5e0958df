"""Obstacle primitives with analytic signed distance and surface sampling.

3-D: ``Box``, ``Sphere``, ``Cylinder`` with a ``Pose`` (position + rotation; quaternions in either
xyzw (MoveIt) or wxyz (robometrics) order through the named constructors). 2-D: ``Circle``,
``Rectangle``. ``sdf(points)`` is negative inside; ``surface_points(spacing)`` samples the surface on a
grid of roughly ``spacing`` metres.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import InvalidInputError


def _quat_wxyz_to_matrix(q: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(q)
    if not np.isfinite(n) or n < 1e-9:
        raise InvalidInputError(f"quaternion {q.tolist()} has zero or non-finite norm")
    w, x, y, z = q / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


@dataclass(frozen=True)
class Pose:
    """``T_frame_object``: ``x_frame = rotation @ x_object + position``."""

    position: np.ndarray = field(default_factory=lambda: np.zeros(3))
    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))

    @classmethod
    def from_xyzw(cls, position, quaternion_xyzw) -> "Pose":
        x, y, z, w = np.asarray(quaternion_xyzw, dtype=float)
        return cls(np.asarray(position, dtype=float), _quat_wxyz_to_matrix(np.array([w, x, y, z])))

    @classmethod
    def from_wxyz(cls, position, quaternion_wxyz) -> "Pose":
        return cls(np.asarray(position, dtype=float), _quat_wxyz_to_matrix(np.asarray(quaternion_wxyz, dtype=float)))

    @classmethod
    def from_matrix(cls, T) -> "Pose":
        """From a 4x4 homogeneous matrix (its rotation block taken as it is)."""
        T = np.asarray(T, dtype=float)
        if T.shape != (4, 4):
            raise InvalidInputError(f"a pose matrix must be 4x4, got shape {T.shape}")
        return cls(T[:3, 3].copy(), T[:3, :3].copy())

    @property
    def matrix(self) -> np.ndarray:
        """``(4, 4)`` homogeneous."""
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = self.rotation, self.position
        return T

    def inverse(self) -> "Pose":
        return Pose(-self.rotation.T @ self.position, self.rotation.T.copy())

    def __matmul__(self, other: "Pose") -> "Pose":
        return Pose(self.rotation @ other.position + self.position, self.rotation @ other.rotation)

    def to_local(self, x: np.ndarray) -> np.ndarray:
        return (x - self.position) @ self.rotation

    def to_frame(self, x: np.ndarray) -> np.ndarray:
        return x @ self.rotation.T + self.position


def _grid(lo: float, hi: float, spacing: float) -> np.ndarray:
    n = max(2, int(np.ceil((hi - lo) / spacing)) + 1)
    return np.linspace(lo, hi, n)


def _box_sdf(x: np.ndarray, half: np.ndarray) -> np.ndarray:
    q = np.abs(x) - half
    return np.linalg.norm(np.maximum(q, 0), axis=-1) + np.minimum(q.max(-1), 0)


def _box_surface(half: np.ndarray, spacing: float) -> np.ndarray:
    dim = len(half)
    pts = []
    for axis in range(dim):
        others = [a for a in range(dim) if a != axis]
        grids = np.meshgrid(*[_grid(-half[a], half[a], spacing) for a in others], indexing="ij")
        flat = np.stack([g.ravel() for g in grids], 1)
        for sign in (-1.0, 1.0):
            p = np.zeros((len(flat), dim))
            p[:, others] = flat
            p[:, axis] = sign * half[axis]
            pts.append(p)
    return np.unique(np.round(np.concatenate(pts), 12), axis=0)


@dataclass(frozen=True)
class Box:
    size: np.ndarray  # full edge lengths (3,)
    pose: Pose = field(default_factory=Pose)
    name: str = ""
    dim = 3

    def sdf(self, x: np.ndarray) -> np.ndarray:
        return _box_sdf(self.pose.to_local(x), np.asarray(self.size) / 2)

    def surface_points(self, spacing: float) -> np.ndarray:
        return self.pose.to_frame(_box_surface(np.asarray(self.size) / 2, spacing))


@dataclass(frozen=True)
class Sphere:
    radius: float
    pose: Pose = field(default_factory=Pose)
    name: str = ""
    dim = 3

    def sdf(self, x: np.ndarray) -> np.ndarray:
        return np.linalg.norm(x - self.pose.position, axis=-1) - self.radius

    def surface_points(self, spacing: float) -> np.ndarray:
        n = max(8, int(np.ceil(4 * np.pi * self.radius**2 / spacing**2)))
        k = np.arange(n) + 0.5  # Fibonacci lattice: near-uniform, deterministic
        phi = np.arccos(1 - 2 * k / n)
        theta = np.pi * (1 + 5**0.5) * k
        u = np.stack([np.cos(theta) * np.sin(phi), np.sin(theta) * np.sin(phi), np.cos(phi)], 1)
        return self.pose.position + self.radius * u


@dataclass(frozen=True)
class Cylinder:
    radius: float
    height: float  # along the local z axis, centred on the pose
    pose: Pose = field(default_factory=Pose)
    name: str = ""
    dim = 3

    def sdf(self, x: np.ndarray) -> np.ndarray:
        p = self.pose.to_local(x)
        d = np.stack([np.linalg.norm(p[:, :2], axis=-1) - self.radius, np.abs(p[:, 2]) - self.height / 2], -1)
        return np.linalg.norm(np.maximum(d, 0), axis=-1) + np.minimum(d.max(-1), 0)

    def surface_points(self, spacing: float) -> np.ndarray:
        r, h = self.radius, self.height / 2
        n_ring = max(8, int(np.ceil(2 * np.pi * r / spacing)))
        ang = np.linspace(0, 2 * np.pi, n_ring, endpoint=False)
        side = [np.c_[r * np.cos(ang), r * np.sin(ang), np.full(n_ring, z)] for z in _grid(-h, h, spacing)]
        caps = []
        for rr in _grid(0, r, spacing)[:-1]:
            m = max(1, int(np.ceil(2 * np.pi * rr / spacing)))
            a = np.linspace(0, 2 * np.pi, m, endpoint=False)
            for z in (-h, h):
                caps.append(np.c_[rr * np.cos(a), rr * np.sin(a), np.full(m, z)])
        return self.pose.to_frame(np.concatenate(side + caps))


@dataclass(frozen=True)
class Circle:
    center: np.ndarray  # (2,)
    radius: float
    name: str = ""
    dim = 2

    def sdf(self, x: np.ndarray) -> np.ndarray:
        return np.linalg.norm(x - np.asarray(self.center), axis=-1) - self.radius

    def surface_points(self, spacing: float) -> np.ndarray:
        n = max(8, int(np.ceil(2 * np.pi * self.radius / spacing)))
        a = np.linspace(0, 2 * np.pi, n, endpoint=False)
        return np.asarray(self.center) + self.radius * np.stack([np.cos(a), np.sin(a)], 1)


@dataclass(frozen=True)
class Rectangle:
    center: np.ndarray  # (2,)
    size: np.ndarray  # (2,) full side lengths
    angle: float = 0.0  # rotation about z, radians
    name: str = ""
    dim = 2

    def _R(self) -> np.ndarray:
        c, s = np.cos(self.angle), np.sin(self.angle)
        return np.array([[c, -s], [s, c]])

    def sdf(self, x: np.ndarray) -> np.ndarray:
        return _box_sdf((x - np.asarray(self.center)) @ self._R(), np.asarray(self.size) / 2)

    def surface_points(self, spacing: float) -> np.ndarray:
        return _box_surface(np.asarray(self.size) / 2, spacing) @ self._R().T + np.asarray(self.center)


Primitive = Box | Sphere | Cylinder | Circle | Rectangle
