"""``Scene``: obstacle primitives in the robot's base frame, read from MotionBenchMaker files."""

from __future__ import annotations

import math
import numbers
import os
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from .._arrays import as_points, check_count
from .._io import read_yaml
from ..errors import FileFormatError, InvalidInputError
from .benchmarks import scene_problem_path
from .primitives import Box, Circle, Cylinder, Pose, Primitive, Rectangle, Sphere


MAX_CLOUD_POINTS = 2_000_000  # a surface cloud's default ceiling: ~24 MB as float32, seconds to make


@dataclass(frozen=True)
class Scene:
    """A set of primitives of one dimension (2 or 3), all in the robot's base frame."""

    obstacles: tuple[Primitive, ...] = ()
    dim: int = 3
    name: str = ""

    def __post_init__(self) -> None:
        bad = [o for o in self.obstacles if o.dim != self.dim]
        if bad:
            raise InvalidInputError(
                f"scene '{self.name}' is {self.dim}-D but holds a {bad[0].dim}-D {type(bad[0]).__name__}"
            )

    def __len__(self) -> int:
        return len(self.obstacles)

    def sdf(self, points) -> np.ndarray:
        """``(N,)`` signed distance of ``points: (N, dim)`` to the nearest obstacle (+inf if empty)."""
        p, _ = as_points(points, self.dim)
        x = p.double().numpy()
        if not self.obstacles:
            return np.full(len(x), np.inf)
        return np.min([o.sdf(x) for o in self.obstacles], axis=0)

    def point_cloud(self, spacing: float, max_points: int = MAX_CLOUD_POINTS) -> np.ndarray:
        """``(N, dim)`` float32 points on the obstacles' surfaces, about ``spacing`` (m) apart. A spacing
        that would give more than ``max_points`` points (estimated from the surfaces' areas before any
        is made) is an ``InvalidInputError`` stating the size it would have."""
        if (
            isinstance(spacing, bool)
            or not isinstance(spacing, numbers.Real)
            or not math.isfinite(spacing)
            or not spacing > 0
        ):
            raise InvalidInputError(f"spacing must be a finite number > 0 (m), got {spacing!r}")
        check_count("max_points", max_points, 1)
        if not self.obstacles:
            return np.zeros((0, self.dim), dtype=np.float32)
        estimate = sum(_surface_points_estimate(o, float(spacing)) for o in self.obstacles)
        if estimate > max_points:
            raise InvalidInputError(
                f"spacing {spacing} m would give about {estimate:.3g} points ({estimate * 12 / 2**30:.2f} GiB as "
                f"float32), above max_points = {max_points}: use a larger spacing or raise max_points"
            )
        return np.concatenate([o.surface_points(spacing) for o in self.obstacles]).astype(np.float32)

    def transformed(self, T: Pose) -> "Scene":
        """The scene with every 3-D obstacle re-posed by ``T`` (``T @ pose``)."""
        if self.dim != 3:
            raise InvalidInputError("only 3-D scenes can be re-posed")
        return replace(self, obstacles=tuple(replace(o, pose=T @ o.pose) for o in self.obstacles))

    # ------------------------------------------------------------------ readers
    @classmethod
    def from_yaml(cls, path: str | os.PathLike, base_offset: Pose | None = None) -> "Scene":
        """A MoveIt planning-scene YAML (MotionBenchMaker): boxes, spheres, cylinders; xyzw quaternions.

        MoveIt dimensions: box ``[x, y, z]``, sphere ``[r]``, cylinder ``[height, radius]``. Give the
        problem's ``base_offset`` (see ``from_problem``) to move the scene into the robot's frame.
        """
        doc = read_yaml(path, "scene file")
        try:
            objects = doc["world"]["collision_objects"]  # type: ignore[index]
        except (TypeError, KeyError) as exc:
            raise FileFormatError(f"{path}: expected world.collision_objects") from exc
        obstacles: list[Primitive] = []
        for obj in objects or []:
            for k, (prim, pose) in enumerate(zip(obj.get("primitives", []), obj.get("primitive_poses", []))):
                name = f"{obj.get('id', 'object')}" + (f"_{k}" if k else "")
                obstacles.append(moveit_primitive(prim, pose, name, path))
        scene = cls(tuple(obstacles), 3, Path(path).stem)
        return scene.transformed(base_offset) if base_offset is not None else scene

    @classmethod
    def benchmark(cls, name: str) -> "Scene":
        """A shipped MotionBenchMaker scene by name (``cssdf.scenes.benchmarks.scene_names()``), in the
        Panda's base frame: ``Scene.benchmark("bookshelf_small")``."""
        return cls.from_problem(scene_problem_path(name))

    @classmethod
    def from_problem(cls, path: str | os.PathLike) -> "Scene":
        """The scene a MotionBenchMaker problem file names, in the robot's frame.

        MotionBenchMaker applies ``base_offset`` to the scene to express it in the robot's base frame
        (``x_base = R x_scene + t``): e.g. the small bookshelf's bottom board at z = 1.0 with offset
        z = -0.7 sits 0.3 m above the base, matching the robometrics copy of that problem.
        """
        path = Path(path)
        doc = read_yaml(path, "problem file")
        try:
            uri = doc["scene"]  # type: ignore[index]
            off = doc.get("base_offset", {})  # type: ignore[union-attr]
        except (TypeError, KeyError) as exc:
            raise FileFormatError(f"{path}: a problem file needs 'scene'") from exc
        prefix = "package://motion_bench_maker/"
        if not str(uri).startswith(prefix):
            raise FileFormatError(f"{path}: scene '{uri}' is not a motion_bench_maker package URI")
        scene_path = path.parent.parent.parent / str(uri)[len(prefix) :]
        T_base_scene = Pose.from_xyzw(off.get("position", [0, 0, 0]), off.get("orientation", [0, 0, 0, 1]))
        scene = cls.from_yaml(scene_path, base_offset=T_base_scene)
        return replace(scene, name=path.stem)


def moveit_primitive(prim: dict, pose: dict, name: str, path) -> Primitive:
    """One MoveIt primitive (``type``, ``dimensions``) at its pose (``position``, xyzw ``orientation``);
    ``path`` names the file in errors."""
    try:
        kind = str(prim["type"]).lower()
        dims = [float(d) for d in prim["dimensions"]]
        p = Pose.from_xyzw(pose["position"], pose.get("orientation", [0, 0, 0, 1]))
    except (TypeError, KeyError, ValueError) as exc:
        raise FileFormatError(f"{path}: object '{name}' needs type, dimensions and a pose") from exc
    if kind == "box" and len(dims) == 3:
        return Box(np.array(dims), p, name)
    if kind == "sphere" and len(dims) == 1:
        return Sphere(dims[0], p, name)
    if kind == "cylinder" and len(dims) == 2:
        return Cylinder(radius=dims[1], height=dims[0], pose=p, name=name)
    raise FileFormatError(f"{path}: object '{name}' has unsupported type '{kind}' with dimensions {dims}")


def _surface_points_estimate(o, spacing: float) -> float:
    """About how many points ``o.surface_points(spacing)`` makes (its area or perimeter over the spacing)."""
    if isinstance(o, Box):
        a, b, c = (float(x) for x in np.asarray(o.size))
        return 2 * (a * b + b * c + c * a) / spacing**2 + 4 * (a + b + c) / spacing
    if isinstance(o, Sphere):
        return max(8.0, 4 * math.pi * o.radius**2 / spacing**2)
    if isinstance(o, Cylinder):
        return 2 * math.pi * o.radius * (o.height + o.radius) / spacing**2 + 4 * math.pi * o.radius / spacing
    if isinstance(o, Circle):
        return max(8.0, 2 * math.pi * o.radius / spacing)
    if isinstance(o, Rectangle):
        a, b = (float(x) for x in np.asarray(o.size))
        return 2 * (a + b) / spacing + 4
    return 0.0


def scene_2d(obstacles: list[Circle | Rectangle], name: str = "") -> Scene:
    return Scene(tuple(obstacles), 2, name)
