"""The trajectory file ``cssdf plan`` writes and ``cssdf view --plan`` reads.

JSON: ``robot``, ``joints``, ``method``, ``success``, ``planning_time_s``, ``length_rad``, ``times (K,)`` (s),
``waypoints (K, dof)`` (rad), ``info`` (the plan's record, ``verification`` among it) and ``obstacles`` (what
the plan was given, as the command line named it, files by absolute path: ``scene`` / ``benchmark`` /
``cloud`` / ``problem`` + ``index``, and ``spacing``; empty where the caller named none), so a viewer shows
the same cell. CSV: ``t`` and one column per joint (no record; ``read_trajectory`` reads the JSON form).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .._io import atomic_write_text
from ..errors import FileFormatError, MissingFileError, RobotMismatchError
from .result import PlanResult


@dataclass(frozen=True)
class TrajectoryFile:
    """A read trajectory file: ``robot`` (name), ``joints``, ``times (K,)``, ``waypoints (K, dof)``,
    ``method``, ``success``, ``verified`` (the plan's verification said ok; None where the file has no
    record), ``obstacles`` (module doc), ``info``."""

    robot: str
    joints: list
    times: np.ndarray
    waypoints: np.ndarray
    method: str = ""
    success: bool = False
    verified: bool | None = None
    obstacles: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)


def trajectory_of(robot, result: PlanResult, obstacles: dict | None = None) -> TrajectoryFile:
    """``result`` of a plan for ``robot`` as the file holds it (``write_trajectory`` writes this)."""
    verification = result.info.get("verification")
    return TrajectoryFile(
        robot=robot.name,
        joints=list(robot.joint_names),
        times=np.asarray(result.times, np.float64),
        waypoints=np.asarray(result.waypoints, np.float64),
        method=result.method,
        success=bool(result.success),
        verified=None if not isinstance(verification, dict) else bool(verification.get("ok")),
        obstacles=dict(obstacles or {}),
        info={k: v for k, v in result.info.items() if k != "candidates"},
    )


def write_trajectory(path: str | Path, robot, result: PlanResult, obstacles: dict | None = None) -> Path:
    """``result`` for ``robot`` to ``path`` (.json, or .csv: times and joints only), atomically."""
    path = Path(path)
    names = robot.joint_names
    if path.suffix == ".csv":
        rows = ["t," + ",".join(names)] + [
            f"{t:.6f}," + ",".join(f"{v:.9f}" for v in q) for t, q in zip(result.times, result.waypoints)
        ]
        atomic_write_text(path, "\n".join(rows) + "\n")
        return path
    t = trajectory_of(robot, result, obstacles)
    doc = {
        "robot": t.robot,
        "joints": t.joints,
        "method": t.method,
        "success": t.success,
        "planning_time_s": result.planning_time_s,
        "length_rad": result.length,
        "times": t.times.tolist(),
        "waypoints": t.waypoints.tolist(),
        "obstacles": t.obstacles,
        "info": t.info,
    }
    atomic_write_text(path, json.dumps(doc, indent=1, default=float))
    return path


def read_trajectory(path: str | Path, robot=None) -> TrajectoryFile:
    """The JSON trajectory file at ``path``; with ``robot`` given, one made for another robot (or with
    another number of joints) is a ``RobotMismatchError`` naming both."""
    path = Path(path)
    if not path.is_file():
        raise MissingFileError(f"trajectory file {path} does not exist")
    try:
        doc = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise FileFormatError(f"{path}: not a JSON trajectory file ({exc}); cssdf plan --out F.json writes one") from (
            exc
        )
    missing = [k for k in ("robot", "times", "waypoints") if not isinstance(doc, dict) or k not in doc]
    if missing:
        raise FileFormatError(f"{path}: a trajectory file needs {', '.join(missing)} (cssdf plan --out F.json)")
    try:
        times = np.asarray(doc["times"], np.float64).reshape(-1)
        waypoints = np.asarray(doc["waypoints"], np.float64)
    except (TypeError, ValueError) as exc:
        raise FileFormatError(f"{path}: times and waypoints must be numbers ({exc})") from exc
    if waypoints.ndim != 2 or len(waypoints) != len(times) or len(times) == 0:
        raise FileFormatError(
            f"{path}: waypoints must be (K, dof) with K = len(times) > 0, got {waypoints.shape} and {times.shape}"
        )
    if not (np.all(np.isfinite(times)) and np.all(np.isfinite(waypoints))):
        raise FileFormatError(f"{path}: times or waypoints hold NaN or inf")
    if np.any(np.diff(times) < 0):
        raise FileFormatError(f"{path}: times must not decrease")
    if not isinstance(doc.get("obstacles") or {}, dict) or not isinstance(doc.get("joints") or [], list):
        raise FileFormatError(f"{path}: obstacles must be a mapping and joints a list of names")
    if robot is not None and (doc["robot"] != robot.name or waypoints.shape[1] != robot.dof):
        raise RobotMismatchError(
            f"{path} is a trajectory for robot '{doc['robot']}' ({waypoints.shape[1]} joints), "
            f"not for '{robot.name}' ({robot.dof} joints)"
        )
    info = doc.get("info") or {}
    verification = info.get("verification") if isinstance(info, dict) else None
    return TrajectoryFile(
        robot=str(doc["robot"]),
        joints=list(doc.get("joints") or []),
        times=times,
        waypoints=waypoints,
        method=str(doc.get("method", "")),
        success=bool(doc.get("success", False)),
        verified=None if not isinstance(verification, dict) else bool(verification.get("ok")),
        obstacles=dict(doc.get("obstacles") or {}),
        info=info if isinstance(info, dict) else {},
    )
