"""The robot as the viewer draws it: one triangle mesh per collision geometry object of its URDF (what
the exact checker judges), each fixed in its body's joint frame, posed by forward kinematics.

A robot without a URDF (planar2) is its spheres: each is drawn as a sphere of its own radius. Meshes are
read with trimesh (a dependency of viser, the ``view`` extra); boxes, cylinders, spheres and capsules of
the URDF are made from their dimensions.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from ..errors import FileFormatError, MissingFileError
from ..robots.robot import Robot
from ._deps import require

SPHERE_SUBDIVISIONS = 2  # icosphere subdivisions of a drawn sphere (320 triangles)


@dataclass(frozen=True)
class BodyMesh:
    """``name``, ``body`` (the joint whose frame carries it; -1: the base), ``placement (4, 4)`` in that
    frame, ``vertices (V, 3)`` float32 in the mesh's own frame, ``faces (F, 3)`` int32."""

    name: str
    body: int
    placement: np.ndarray
    vertices: np.ndarray
    faces: np.ndarray


def _translation(x: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = x
    return T


def _shape_mesh(trimesh, geometry, mesh_path: str, scale: np.ndarray, name: str):
    """A trimesh of one coal shape, or of its mesh file."""
    kind = type(geometry).__name__
    if kind == "Box":
        return trimesh.creation.box(extents=2.0 * np.asarray(geometry.halfSide))
    if kind == "Cylinder":
        return trimesh.creation.cylinder(radius=geometry.radius, height=2.0 * geometry.halfLength, sections=24)
    if kind == "Sphere":
        return trimesh.creation.icosphere(subdivisions=SPHERE_SUBDIVISIONS, radius=geometry.radius)
    if kind == "Capsule":
        return trimesh.creation.capsule(height=2.0 * geometry.halfLength, radius=geometry.radius)
    path = Path(mesh_path)
    if not path.is_file():
        raise MissingFileError(f"mesh of '{name}' not found: {path}")
    try:
        mesh = trimesh.load(str(path), force="mesh")
    except Exception as exc:  # trimesh raises many kinds for an unreadable file
        raise FileFormatError(f"mesh of '{name}' ({path}) could not be read: {exc}") from exc
    mesh.apply_scale(np.asarray(scale, np.float64))
    return mesh


def robot_meshes(robot: Robot) -> list[BodyMesh]:
    """The robot's drawn geometry (module doc)."""
    trimesh = require("trimesh")
    out = []
    if robot.urdf_model is None:  # the spheres are the geometry
        unit = trimesh.creation.icosphere(subdivisions=SPHERE_SUBDIVISIONS, radius=1.0)
        bodies = robot.sphere_body.numpy()
        for s, (local, r) in enumerate(zip(robot.sphere_local, robot.sphere_radius.numpy())):
            out.append(
                BodyMesh(
                    f"sphere_{s}",
                    int(bodies[s]),
                    _translation(local),
                    (unit.vertices * float(r)).astype(np.float32),
                    unit.faces.astype(np.int32),
                )
            )
        return out
    for g in robot.urdf_model.geom.geometryObjects:
        mesh = _shape_mesh(trimesh, g.geometry, g.meshPath, g.meshScale, g.name)
        out.append(
            BodyMesh(
                g.name,
                int(g.parentJoint) - 1,
                np.asarray(g.placement.homogeneous, np.float64),
                np.asarray(mesh.vertices, np.float32),
                np.asarray(mesh.faces, np.int32),
            )
        )
    return out


def body_poses(robot: Robot, q: np.ndarray) -> np.ndarray:
    """``q (dof,)`` -> ``(dof + 1, 4, 4)``: the base (index 0, the identity) and each joint's frame."""
    R, t = robot.chain.forward(torch.as_tensor(np.asarray(q, np.float64)[None]))
    T = np.tile(np.eye(4), (robot.dof + 1, 1, 1))
    T[1:, :3, :3] = R[0].numpy()
    T[1:, :3, 3] = t[0].numpy()
    return T


def mesh_poses(robot: Robot, meshes: list[BodyMesh], q: np.ndarray) -> np.ndarray:
    """``(M, 4, 4)``: each mesh's pose in the base frame at ``q (dof,)``."""
    bodies = body_poses(robot, q)
    return np.stack([bodies[m.body + 1] @ m.placement for m in meshes])
