"""Convex hulls of a URDF robot's collision geometry.

The exact checker and the sphere fitter both work on the convex hull of every collision geometry
object (meshes, boxes, cylinders, spheres): hulls give real penetration depths in coal and a simple
inside test (``A x + b <= 0``). A hull contains its mesh, so anything conservative for the hull is
conservative for the mesh.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull

from ..errors import RobotModelError


@dataclass(frozen=True)
class Hull:
    """A convex hull in its body's joint frame: vertices ``(V, 3)``, facets ``A x + b <= 0`` ``(F, 4)``."""

    name: str
    link: str
    body: int
    vertices: np.ndarray
    equations: np.ndarray
    triangles: np.ndarray  # (T, 3) vertex indices into ``vertices``
    volume: float

    def contains(self, x: np.ndarray, tol: float = 0.0) -> np.ndarray:
        """``x: (..., 3)`` in the joint frame -> bool ``(...)``."""
        return (x @ self.equations[:, :3].T + self.equations[:, 3] <= tol).all(-1)

    def transformed(self, T: np.ndarray) -> "Hull":
        """The same hull with vertices mapped by the 4x4 ``T`` (e.g. into the link frame)."""
        return hull_from_points(self.name, self.link, self.body, self.vertices @ T[:3, :3].T + T[:3, 3])

    def sample_surface(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``(n, 3)`` points uniform over the hull's surface (area-weighted over its triangles)."""
        tri = self.vertices[self.triangles]  # (T, 3, 3)
        area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
        k = rng.choice(len(tri), size=n, p=area / area.sum())
        u, v = rng.random(n), rng.random(n)
        flip = u + v > 1
        u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
        t = tri[k]
        return t[:, 0] + u[:, None] * (t[:, 1] - t[:, 0]) + v[:, None] * (t[:, 2] - t[:, 0])

    def sample_volume(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``(n, 3)`` points uniform inside the hull (rejection from its bounding box)."""
        lo, hi = self.vertices.min(0), self.vertices.max(0)
        out: list[np.ndarray] = []
        while sum(len(o) for o in out) < n:
            x = lo + rng.random((4 * n, 3)) * (hi - lo)
            out.append(x[self.contains(x)])
        return np.concatenate(out)[:n]


def hull_from_points(name: str, link: str, body: int, points: np.ndarray) -> Hull:
    try:
        h = ConvexHull(points)
    except Exception as exc:  # qhull: flat or degenerate geometry
        raise RobotModelError(f"collision geometry '{name}' of link '{link}' has no 3-D convex hull: {exc}") from exc
    idx = h.vertices
    remap = -np.ones(len(points), dtype=np.int64)
    remap[idx] = np.arange(len(idx))
    return Hull(
        name=name,
        link=link,
        body=body,
        vertices=points[idx],
        equations=h.equations,
        triangles=remap[h.simplices],
        volume=float(h.volume),
    )


def _shape_points(geometry) -> np.ndarray:
    """Points whose hull contains the coal shape (circumscribed polygons for round shapes)."""
    import coal

    if isinstance(geometry, coal.BVHModelBase):
        return np.asarray(geometry.vertices(), dtype=np.float64)
    if isinstance(geometry, coal.Box):
        h = np.asarray(geometry.halfSide)
        return np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * h
    n = 32
    ang = np.linspace(0, 2 * np.pi, n, endpoint=False)
    grow = 1.0 / np.cos(np.pi / n)  # circumscribed polygon: contains the circle
    if isinstance(geometry, coal.Cylinder):
        r, hz = geometry.radius * grow, geometry.halfLength
        ring = np.stack([r * np.cos(ang), r * np.sin(ang)], 1)
        return np.concatenate([np.c_[ring, np.full(n, -hz)], np.c_[ring, np.full(n, hz)]])
    if isinstance(geometry, coal.Sphere):
        # a fine lat-long polyhedron scaled to circumscribe the sphere
        th, ph = np.meshgrid(np.linspace(0, np.pi, 17), ang)
        pts = np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], -1).reshape(-1, 3)
        return pts * geometry.radius * grow * grow
    raise RobotModelError(f"unsupported collision geometry {type(geometry).__name__}")


def robot_hulls(urdf_model) -> list[Hull]:
    """One hull per collision geometry object, in its body's joint frame (reduced model)."""
    model, geom = urdf_model.model, urdf_model.geom
    hulls = []
    for g in geom.geometryObjects:
        T = np.asarray(g.placement.homogeneous)
        pts = _shape_points(g.geometry)  # BVH vertices already carry the URDF mesh scale
        pts = pts @ T[:3, :3].T + T[:3, 3]
        link = model.frames[g.parentFrame].name
        hulls.append(hull_from_points(g.name, link, int(g.parentJoint) - 1, pts))
    return hulls
