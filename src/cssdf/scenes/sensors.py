"""Simulated depth cameras: the point cloud a planner sees of a scene (MotionBenchMaker's ``sensors_*.yaml``).

A ``DepthCamera`` is a pinhole camera (``fx``, ``fy``, ``width`` x ``height``, returns between ``z_near`` and
``z_far`` along its optical axis), cast against a ``Scene``'s primitives exactly (rays against boxes,
cylinders and spheres, the nearest hit per pixel). MotionBenchMaker's camera (``camera.yaml``: 640 x 480,
f = 550 px, 0.01-10 m) is ``MBM_CAMERA``.

``SensorRig`` is a sensor file: for each ``look_objects`` entry (an object and a point in its frame) and each
``cam_points`` position (base frame), a camera at the position looking at the point, its x axis level
(MotionBenchMaker's ``lookat``: z towards the target, x = z x up, y = z x x). ``SensorRig.cloud(scene)``
renders every view and keeps one return per occupied voxel of the rig's ``resolution`` (the first in view
order, ``voxel_downsample``): the occupancy MotionBenchMaker builds its octomap from, as measured points on
the surfaces rather than voxel centres, which lie up to ``resolution * sqrt(3) / 2`` off them.

``pixel_stride`` renders every k-th pixel (the intrinsics scaled with it): at the default 4 a pixel spans
1.1 cm at 1.5 m, so the cloud keeps what the full render sees at 1/16 of the rays: every full-resolution
return lies within 2.9 cm of a strided one and 99 % within 1.1 cm (bookshelf_small, sample 3, 9 of its 27
views, what ``tests/scenes/test_sensors.py`` checks).
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from .._io import read_yaml
from ..errors import FileFormatError, InvalidInputError
from .primitives import Box, Cylinder, Sphere
from .scene import Scene
from .voxel import voxel_downsample

PIXEL_STRIDE = 4


@dataclass(frozen=True)
class DepthCamera:
    width: int = 640
    height: int = 480
    fx: float = 550.0
    fy: float = 550.0
    z_near: float = 0.01
    z_far: float = 10.0

    def rays(self, stride: int = 1) -> np.ndarray:
        """``(P, 3)`` ray directions in the camera frame, z = 1 (a hit at ray parameter t lies at depth t)."""
        u = np.arange(0, self.width, stride) + 0.5
        v = np.arange(0, self.height, stride) + 0.5
        uu, vv = np.meshgrid(u, v)
        return np.stack(
            [(uu - self.width / 2) / self.fx, (vv - self.height / 2) / self.fy, np.ones_like(uu)], -1
        ).reshape(-1, 3)

    def render(self, scene: Scene, pose: np.ndarray, stride: int = PIXEL_STRIDE) -> np.ndarray:
        """``pose (4, 4)`` camera in the scene's frame -> ``(N, 3)`` returns in the scene's frame."""
        d_cam = self.rays(stride)
        R, o = pose[:3, :3], pose[:3, 3]
        d = d_cam @ R.T
        t = np.full(len(d), np.inf)
        for prim in scene.obstacles:
            np.minimum(t, _hit(prim, o, d), out=t)
        keep = (t >= self.z_near) & (t <= self.z_far)
        return o + t[keep, None] * d[keep]


MBM_CAMERA = DepthCamera()


def look_at(camera: np.ndarray, target: np.ndarray) -> np.ndarray:
    """``(4, 4)``: a camera at ``camera (3,)`` looking at ``target (3,)``, its x axis horizontal."""
    z = target - camera
    n = np.linalg.norm(z)
    if n < 1e-9:
        raise InvalidInputError(f"a camera at {camera.tolist()} cannot look at its own position")
    z = z / n
    x = np.cross(z, [0.0, 0.0, 1.0])
    if np.linalg.norm(x) < 1e-9:  # looking straight up or down: any horizontal x
        x = np.array([1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, camera
    return T


@dataclass(frozen=True)
class SensorRig:
    """``look (name, point in the object's frame)`` pairs, ``cameras (K, 3)`` positions, ``resolution`` (m)."""

    look: tuple[tuple[str, tuple[float, float, float]], ...]
    cameras: np.ndarray
    resolution: float
    camera: DepthCamera = MBM_CAMERA

    @classmethod
    def from_yaml(cls, path: str | os.PathLike) -> "SensorRig":
        doc = read_yaml(path, "sensor file")
        try:
            look = tuple((str(e["name"]), tuple(float(x) for x in e["position"])) for e in doc["look_objects"])
            cams = np.array(doc["cam_points"], dtype=np.float64).reshape(-1, 3)
            res = float(doc["resolution"])
        except (TypeError, KeyError, ValueError) as exc:
            raise FileFormatError(f"{path}: a sensor file needs look_objects, cam_points and resolution") from exc
        return cls(look, cams, res)

    def poses(self, objects: dict[str, np.ndarray]) -> list[np.ndarray]:
        """Every view's camera pose; ``objects``: each object's pose ``(4, 4)`` in the base frame."""
        out = []
        for name, point in self.look:
            if name not in objects:
                raise InvalidInputError(f"sensor looks at object '{name}', not in the scene ({', '.join(objects)})")
            T = objects[name]
            target = T[:3, :3] @ np.asarray(point) + T[:3, 3]
            out += [look_at(c, target) for c in self.cameras]
        return out

    def cloud(
        self, scene: Scene, objects: dict[str, np.ndarray], stride: int = PIXEL_STRIDE, voxel: float | None = None
    ) -> np.ndarray:
        """``(N, 3)`` float32: every view's returns, one per occupied voxel of ``voxel`` (m; default the
        rig's ``resolution``; module doc)."""
        returns = [self.camera.render(scene, T, stride) for T in self.poses(objects)]
        pts = np.concatenate(returns) if returns else np.zeros((0, 3))
        return voxel_downsample(pts, self.resolution if voxel is None else voxel).astype(np.float32)


def _hit(prim, o: np.ndarray, d: np.ndarray) -> np.ndarray:
    """``(P,)``: the ray parameter of the first hit of rays ``o + t d`` (t > 0) on ``prim``, inf if none."""
    R, p = prim.pose.rotation, prim.pose.position
    ol = R.T @ (o - p)
    dl = d @ R  # R^T d for every row
    if isinstance(prim, Box):
        return _box(ol, dl, 0.5 * np.asarray(prim.size, dtype=np.float64))
    if isinstance(prim, Sphere):
        return _quadratic(ol, dl, prim.radius, np.ones(3))
    if isinstance(prim, Cylinder):
        return _cylinder(ol, dl, prim.radius, 0.5 * prim.height)
    raise InvalidInputError(f"a depth camera cannot see a {type(prim).__name__}")


def _box(o: np.ndarray, d: np.ndarray, h: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / d
        t1, t2 = (-h - o) * inv, (h - o) * inv
    lo = np.nanmax(np.minimum(t1, t2), axis=1)
    hi = np.nanmin(np.maximum(t1, t2), axis=1)
    inside = np.all(np.abs(o) <= h)  # a camera inside the box sees its inner faces
    t = np.where(inside, hi, lo)
    return np.where((hi >= lo) & (t > 0), t, np.inf)


def _quadratic(o: np.ndarray, d: np.ndarray, r: float, w: np.ndarray) -> np.ndarray:
    """First t > 0 with ``sum_k w_k (o_k + t d_k)^2 = r^2``."""
    a = (w * d * d).sum(1)
    b = 2 * (w * d).dot(o)
    c = float((w * o * o).sum() - r * r)
    disc = b * b - 4 * a * c
    ok = (disc >= 0) & (a > 0)
    s = np.sqrt(np.where(ok, disc, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        t0, t1 = (-b - s) / (2 * a), (-b + s) / (2 * a)
    t = np.where(t0 > 0, t0, t1)
    return np.where(ok & (t > 0), t, np.inf)


def _cylinder(o: np.ndarray, d: np.ndarray, r: float, h: float) -> np.ndarray:
    side = _quadratic(o, d, r, np.array([1.0, 1.0, 0.0]))
    z = o[2] + side * d[:, 2]
    side = np.where(np.abs(np.where(np.isfinite(side), z, 0.0)) <= h, side, np.inf)
    caps = np.full(len(d), np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        for zc in (-h, h):
            t = (zc - o[2]) / d[:, 2]
            x, y = o[0] + t * d[:, 0], o[1] + t * d[:, 1]
            ok = (t > 0) & (x * x + y * y <= r * r)
            caps = np.where(ok, np.minimum(caps, t), caps)
    return np.minimum(side, caps)
