"""MotionBenchMaker's problem generation, read from its configs (shipped in ``scenes/data/motion_bench_maker``).

A problem file (``configs/problems/<name>_panda.yaml``) names a nominal scene, its variation, its queries
and its sensors, with ``base_offset`` (the scene in the robot's frame) and ``ee_offset``. This module
reads them (``MBMConfig.load(name)``) and draws what MotionBenchMaker's generator draws, without a robot:

- ``sample_scene(rng)``: the nominal scene moved by ``base_offset``, then by the ``World`` variation (in the
  base frame), then each named object by its own variation (in its frame). A variation's ``position``
  bounds each axis, its ``orientation`` each roll / pitch / yaw (rad), composed ``Rz Ry Rx`` (the shipped
  files vary the yaw alone, where every order agrees); ``type: uniform`` is drawn uniform
  within the bounds, ``gaussian`` with the bounds as standard deviations. (MotionBenchMaker's own sampler
  tests the type with an inverted string compare, so its "uniform" files draw Gaussians: we draw what
  the files say.)
- ``goal_poses(objects)`` / ``start_poses(objects)``: per query and object, the pose of the IK tip frame
  (``TIP_FRAME``, the Panda arm group's tip in MotionBenchMaker's robot) ``T_object @ offset @
  ee_offset^-1``, with the query's tolerances: MotionBenchMaker's position region is a box with the
  query's ``position_tol`` as its sides, so the position error allowed is half the smallest side (the
  largest ball inside the box); the orientation error the smallest ``orientation_tol``.
- ``sensors``: the ``SensorRig`` of the sensor file (scenes/sensors.py): the cloud a planner is given,
  one return per ``CLOUD_VOXEL`` (1 cm). MotionBenchMaker's planners get an octomap of ``resolution``
  (2 cm) cubes, which covers every seen surface; points at 2 cm leave gaps a finger passes through to
  reach a can 1 cm away (measured: a path free of every point clipped the can by 7 mm), so the points
  are kept at half the resolution (``sensor_cloud(..., voxel=)`` for others).
- ``start``: the robot state of ``robots_panda.yaml`` (used where the queries give no start query).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from .._io import read_yaml
from ..errors import FileFormatError, UnknownBenchmarkError
from .benchmarks import DATA, scene_names, scene_problem_path
from .primitives import Pose
from .scene import Scene, moveit_primitive
from .sensors import SensorRig

MBM = DATA / "motion_bench_maker"
CLOUD_VOXEL = 0.01  # m: a planner's cloud keeps a return per 1 cm voxel
TIP_FRAME = "panda_link8"
PANDA_JOINTS = [f"panda_joint{i}" for i in range(1, 8)]


@dataclass(frozen=True)
class Variation:
    names: tuple[str, ...]
    position: np.ndarray  # (3,) m
    orientation: np.ndarray  # (3,) rad, roll pitch yaw
    kind: str  # "uniform" or "gaussian"

    def sample(self, rng: np.random.Generator) -> Pose:
        if self.kind == "gaussian":
            p, rpy = rng.normal(0.0, self.position), rng.normal(0.0, self.orientation)
        else:
            p, rpy = rng.uniform(-self.position, self.position), rng.uniform(-self.orientation, self.orientation)
        return Pose(p, _rpy(rpy))


@dataclass(frozen=True)
class Query:
    """A tagged offset from an object: ``offset`` in the object's frame, tolerances (m, rad) per axis."""

    objects: tuple[str, ...]
    tag: str
    offset: Pose
    position_tol: np.ndarray
    orientation_tol: np.ndarray


@dataclass(frozen=True)
class QueryPose:
    """A query on one object: the tip frame's pose (base frame) and the query's tolerances."""

    name: str
    pose: Pose
    position_tol: float
    orientation_tol: float


@dataclass(frozen=True)
class MBMConfig:
    name: str
    objects: tuple[tuple[str, tuple], ...]  # (object id, its primitives) in the scene file's order
    base_offset: Pose
    ee_offset: Pose
    variations: tuple[Variation, ...]
    goal_queries: tuple[Query, ...]
    start_queries: tuple[Query, ...]
    sensors: SensorRig
    start: np.ndarray  # (7,) the robot state of robots_panda.yaml

    @classmethod
    @functools.cache
    def load(cls, name: str) -> "MBMConfig":
        """A shipped scene by name (``scene_names()``); an unknown one lists the valid ones (read once)."""
        if name not in scene_names():
            raise UnknownBenchmarkError(
                f"unknown MotionBenchMaker scene '{name}'; shipped: {', '.join(scene_names())} (kitchen and "
                "table_bars are URDF scenes whose meshes MotionBenchMaker's configs do not include)"
            )
        path = scene_problem_path(name)
        doc = read_yaml(path, "problem file")
        try:
            objects = _objects(_package(doc["scene"]))
            queries = read_yaml(_package(doc["queries"]), "queries file")
            variations = read_yaml(_package(doc["variation"]), "variation file") or []
            sensors = SensorRig.from_yaml(_package(doc["sensors"]))
            base = _pose(doc.get("base_offset", {}))
            ee = _pose(doc.get("ee_offset", {}))
            robot = read_yaml(MBM / "configs" / "robots_panda.yaml", "robot file")["robot_state"]["joint_state"]
            start = np.array([robot["position"][robot["name"].index(j)] for j in PANDA_JOINTS], dtype=np.float64)
            return cls(
                name=name,
                objects=objects,
                base_offset=base,
                ee_offset=ee,
                variations=tuple(
                    Variation(
                        tuple(v["names"]),
                        np.asarray(v["position"], float),
                        np.asarray(v["orientation"], float),
                        str(v.get("type", "uniform")),
                    )
                    for v in variations
                ),
                goal_queries=tuple(_query(q) for q in queries.get("goal_queries") or []),
                start_queries=tuple(_query(q) for q in queries.get("start_queries") or []),
                sensors=sensors,
                start=start,
            )
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            raise FileFormatError(f"{path}: not a MotionBenchMaker problem set ({exc!r})") from exc

    def sample_scene(self, rng: np.random.Generator) -> tuple[Scene, dict[str, np.ndarray]]:
        """A scene of the variation (module doc) and every object's pose ``(4, 4)`` (its first primitive's)."""
        poses = {oid: self.base_offset @ prims[0].pose for oid, prims in self.objects}
        local = {oid: [prims[0].pose.inverse() @ p.pose for p in prims] for oid, prims in self.objects}
        for v in self.variations:
            if "World" in v.names:
                T = v.sample(rng)
                poses = {k: T @ P for k, P in poses.items()}
        for v in self.variations:
            if "World" in v.names:
                continue
            for name in v.names:
                if name in poses:
                    poses[name] = poses[name] @ v.sample(rng)
        prims = []
        for oid, ps in self.objects:
            for p, L in zip(ps, local[oid]):
                prims.append(replace(p, pose=poses[oid] @ L))
        return Scene(tuple(prims), 3, self.name), {k: P.matrix for k, P in poses.items()}

    def goal_poses(self, objects: dict[str, np.ndarray]) -> list[QueryPose]:
        return self._poses(self.goal_queries, objects)

    def start_poses(self, objects: dict[str, np.ndarray]) -> list[QueryPose]:
        return self._poses(self.start_queries, objects)

    def _poses(self, queries, objects) -> list[QueryPose]:
        out = []
        for q in queries:
            for name in q.objects:
                if name not in objects:
                    raise FileFormatError(f"{self.name}: a query names object '{name}', not in the scene")
                T = Pose.from_matrix(objects[name]) @ q.offset @ self.ee_offset.inverse()
                tol = float(0.5 * q.position_tol.min()), float(q.orientation_tol.min())
                out.append(QueryPose(f"{name}_{q.tag}", T, *tol))
        return out


def sample_scene(name: str, seed: int, sample: int) -> tuple[Scene, dict[str, np.ndarray]]:
    """Sample ``sample`` of seed ``seed`` of scene ``name``: its generator is ``default_rng([seed, sample])``
    and the scene its first draw (planning/mbm_problems.py), so a problem file can name it by the three."""
    return MBMConfig.load(name).sample_scene(np.random.default_rng([int(seed), int(sample)]))


def sensor_cloud(name: str, seed: int, sample: int, voxel: float = CLOUD_VOXEL) -> np.ndarray:
    """``(N, 3)`` float32: that sample's scene as its sensor file's cameras see it (scenes/sensors.py), one
    return per ``voxel`` (module doc)."""
    scene, objects = sample_scene(name, seed, sample)
    return MBMConfig.load(name).sensors.cloud(scene, objects, voxel=voxel)


def _package(uri: str) -> Path:
    prefix = "package://motion_bench_maker/"
    if not str(uri).startswith(prefix):
        raise FileFormatError(f"'{uri}' is not a motion_bench_maker package URI")
    return MBM / str(uri)[len(prefix) :]


def _objects(path: Path) -> tuple[tuple[str, tuple], ...]:
    doc = read_yaml(path, "scene file")
    out = []
    for obj in doc["world"]["collision_objects"] or []:
        oid = str(obj.get("id", "object"))
        prims = tuple(
            moveit_primitive(prim, pose, oid + (f"_{k}" if k else ""), path)
            for k, (prim, pose) in enumerate(zip(obj.get("primitives", []), obj.get("primitive_poses", [])))
        )
        if prims:
            out.append((oid, prims))
    return tuple(out)


def _pose(d: dict) -> Pose:
    return Pose.from_xyzw(d.get("position", [0, 0, 0]), d.get("orientation", [0, 0, 0, 1]))


def _query(q: dict) -> Query:
    off = q["offset"]
    return Query(
        tuple(q["objects"]),
        str(q["tag"]),
        _pose(off),
        np.asarray(off["position_tol"], float),
        np.asarray(off["orientation_tol"], float),
    )


def _rpy(rpy: np.ndarray) -> np.ndarray:
    """Roll, pitch, yaw (rad) -> ``Rz(yaw) Ry(pitch) Rx(roll)``."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx
