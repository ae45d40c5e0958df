"""``Problem``: one motion problem -- a robot, its start, its goal configurations, the obstacles and the
cloud spacing a planner sees them at -- and the two files problems are read from: robometrics YAML problem
sets (``load_problems``) and cssdf's JSON problem lists (``read_problems`` / ``write_problems``).

A JSON problem names its scene by how to rebuild it (``Problem.source``), not by its primitives, so every
planner of an experiment sees the same obstacles and the file stays small.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field

import numpy as np

from .._io import atomic_write_text, read_yaml
from ..errors import FileFormatError, InvalidInputError, NonFiniteInputError, ShapeError
from .benchmarks import problem_set_names, problem_set_path
from .motion_bench_maker import sample_scene, sensor_cloud
from .primitives import Box, Circle, Cylinder, Pose, Primitive, Sphere
from .scene import Scene, scene_2d

SPACING = 0.03  # m between cloud points of a problem whose file gives none (the robometrics sets)
# the keys of Problem.source a JSON problem file may use
SOURCES = ("benchmark", "robometrics", "circles", "motion_bench_maker")


@dataclass(frozen=True)
class Problem:
    """A motion problem. ``start: (dof,)``; ``goals: (K, dof)`` joint goals, best first (``goal`` is
    ``goals[0]``: a robometrics set's IK solutions of its goal pose, or the one goal drawn); ``scene`` the
    obstacles in the robot's base frame; ``spacing`` (m) of the surface cloud a planner is given
    (``points()``); ``source`` how a problem file rebuilds the scene (``{"benchmark": name}``,
    ``{"robometrics": set, "index": i}`` or ``{"circles": [[x, y, r], ...]}``; empty: not writable);
    ``goal_pose`` the goal as the problem set states it (robometrics: the tool pose)."""

    name: str
    robot: str
    start: np.ndarray
    goals: np.ndarray
    scene: Scene
    spacing: float = SPACING
    source: dict = field(default_factory=dict)
    goal_pose: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        start = np.asarray(self.start, dtype=float)
        goals = np.asarray(self.goals, dtype=float)
        if goals.ndim == 1:
            goals = goals[None]
        if start.ndim != 1 or goals.ndim != 2 or goals.shape[1] != start.shape[0] or len(goals) == 0:
            raise ShapeError(
                f"problem {self.name}: start must be (dof,) and goals (K, dof) with K >= 1, "
                f"got {start.shape} and {np.shape(self.goals)}"
            )
        if not (np.isfinite(start).all() and np.isfinite(goals).all()):
            raise NonFiniteInputError(f"problem {self.name}: start and goals must be finite")
        if not (isinstance(self.spacing, (int, float)) and np.isfinite(self.spacing) and self.spacing > 0):
            raise InvalidInputError(f"problem {self.name}: spacing must be a number > 0 (m), got {self.spacing!r}")
        object.__setattr__(self, "start", start)
        object.__setattr__(self, "goals", goals)

    @classmethod
    def from_source(cls, name: str, robot: str, start, goals, source: dict, spacing: float = SPACING) -> "Problem":
        """The problem whose scene is rebuilt from ``source``, as a problem file's reader rebuilds it."""
        return cls(name, robot, start, goals, _scene_from(source, name, "the problem's source"), spacing, source)

    @property
    def goal(self) -> np.ndarray:
        """``(dof,)``: the first (best) goal."""
        return self.goals[0]

    @property
    def group(self) -> str:
        """What a table groups the problem under: its benchmark scene (a MotionBenchMaker problem's too),
        ``robometrics`` or ``circles``."""
        s = self.source
        named = s.get("benchmark") or s.get("motion_bench_maker")
        return named or ("robometrics" if "robometrics" in s else "circles" if "circles" in s else "")

    def pose_goal(self) -> tuple[Pose, str]:
        """The goal as a pose and the frame it places (robometrics: ``panda_hand``), from ``goal_pose``."""
        g = self.goal_pose
        if not g:
            raise InvalidInputError(f"problem {self.name} states no goal pose")
        try:
            return Pose.from_wxyz(g["position_xyz"], g["quaternion_wxyz"]), str(g["frame"])
        except (KeyError, TypeError, ValueError) as exc:
            raise FileFormatError(f"problem {self.name}: goal_pose needs frame, position_xyz, quaternion_wxyz") from exc

    def points(self) -> np.ndarray:
        """``(N, dim)`` float32: what the planner sees of the scene -- a MotionBenchMaker problem's sensor
        cloud (scenes/sensors.py), else the scene's surface cloud at ``spacing``."""
        s = self.source
        if "motion_bench_maker" in s:
            return sensor_cloud(s["motion_bench_maker"], s["seed"], s["sample"])
        return self.scene.point_cloud(self.spacing)

    def to_json(self) -> dict:
        if not any(k in self.source for k in SOURCES):
            raise InvalidInputError(
                f"problem {self.name} has no source to rebuild its scene from ({', '.join(SOURCES)}): "
                "it cannot be written to a problem file"
            )
        return {
            "name": self.name,
            "robot": self.robot,
            "scene": self.source,
            "start": self.start.tolist(),
            "goals": self.goals.tolist(),
            "spacing": self.spacing,
            **({"goal_pose": self.goal_pose} if self.goal_pose else {}),
        }


def write_problems(problems: list[Problem], path: str | os.PathLike) -> None:
    """Writes ``problems`` to a JSON problem file, atomically."""
    atomic_write_text(path, json.dumps({"problems": [p.to_json() for p in problems]}, indent=1))


def read_problems(path: str | os.PathLike) -> list[Problem]:
    """The problems of a JSON problem file (``write_problems``); each scene is rebuilt once per source."""
    try:
        with open(path) as f:
            doc = json.load(f)
    except FileNotFoundError:
        raise
    except (OSError, ValueError) as exc:
        raise FileFormatError(f"{path}: not a cssdf problem file ({exc!r})") from exc
    scenes: dict[str, Scene] = {}
    out = []
    try:
        for d in doc["problems"]:
            key = json.dumps(d["scene"], sort_keys=True)
            if key not in scenes:
                scenes[key] = _scene_from(d["scene"], d["name"], path)
            out.append(
                Problem(
                    d["name"],
                    d["robot"],
                    np.asarray(d["start"], float),
                    np.asarray(d["goals"] if "goals" in d else [d["goal"]], float),  # "goal": one goal
                    scenes[key],
                    float(d["spacing"]),
                    d["scene"],
                    dict(d.get("goal_pose", {})),
                )
            )
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise FileFormatError(f"{path}: not a cssdf problem file ({exc!r})") from exc
    return out


def _scene_from(source: dict, name: str, path) -> Scene:
    if "circles" in source:
        circles = source["circles"]
        return scene_2d([Circle(np.array(c[:2], float), float(c[2]), f"c{i}") for i, c in enumerate(circles)], name)
    if "benchmark" in source:
        return Scene.benchmark(source["benchmark"])
    if "robometrics" in source:
        return load_problems(source["robometrics"])[int(source["index"])].scene
    if "motion_bench_maker" in source:
        return sample_scene(source["motion_bench_maker"], source["seed"], source["sample"])[0]
    raise FileFormatError(f"{path}: problem {name} has an unknown scene {source} (expected one of {SOURCES})")


def load_problems(path: str | os.PathLike) -> list[Problem]:
    """robometrics problem sets: a shipped set by name (``"robometrics-demo"``) or a file in that format
    (cuboids, cylinders and spheres with ``[x, y, z, qw, qx, qy, qz]`` poses), as Panda problems whose
    goals are the set's IK solutions. The obstacles are kept as given, the robot's stand included: the
    checkers and the field leave the links that no joint moves out of obstacle checks (docs/robots.md,
    "Mounts")."""
    if not isinstance(path, (str, os.PathLike)):
        raise InvalidInputError(
            f"load_problems takes a shipped set's name ({', '.join(problem_set_names())}) or a YAML path, "
            f"got {type(path).__name__}"
        )
    given = str(path)
    path = problem_set_path(path)
    doc = read_yaml(path, "problem file")
    if not isinstance(doc, dict):
        raise FileFormatError(f"{path}: expected a mapping of problem-set names to lists of problems")
    out: list[Problem] = []
    for set_name, problems in doc.items():
        for i, pr in enumerate(problems or []):
            name = f"{set_name}/{i}"
            try:
                start = np.asarray(pr["start"], dtype=float)
                goals = np.asarray(pr["goal_ik"], dtype=float)
                obs = pr.get("obstacles", {}) or {}
                prims: list[Primitive] = []
                for oname, o in (obs.get("cuboid") or {}).items():
                    prims.append(Box(np.asarray(o["dims"], float), _wxyz_pose(o["pose"]), oname))
                for oname, o in (obs.get("cylinder") or {}).items():
                    prims.append(Cylinder(float(o["radius"]), float(o["height"]), _wxyz_pose(o["pose"]), oname))
                for oname, o in (obs.get("sphere") or {}).items():
                    prims.append(Sphere(float(o["radius"]), _wxyz_pose(o["pose"]), oname))
            except (TypeError, KeyError, ValueError) as exc:
                raise FileFormatError(f"{path}: problem {name} is malformed ({exc!r})") from exc
            if goals.ndim != 2 or goals.shape[1] != start.shape[0] or start.ndim != 1:
                raise FileFormatError(
                    f"{path}: problem {name} goal_ik must be a list of {start.shape[0]}-joint solutions"
                )
            out.append(
                Problem(
                    name,
                    "panda",
                    start,
                    goals,
                    Scene(tuple(prims), 3, name),
                    source={"robometrics": given, "index": len(out)},
                    goal_pose=dict(pr.get("goal_pose", {})),
                )
            )
    return out


def _wxyz_pose(v) -> Pose:
    v = [float(x) for x in v]
    if len(v) != 7:
        raise ValueError(f"pose needs 7 numbers [x, y, z, qw, qx, qy, qz], got {len(v)}")
    return Pose.from_wxyz(v[:3], v[3:])
