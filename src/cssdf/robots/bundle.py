"""A robot bundle: ``robot.json`` + its sphere file, beside a built field, so that a robot that is not
registered (any URDF) loads again from the folder alone: ``load_robot(folder)``, ``load_field(folder)``.

The URDF and SRDF are referenced, not copied: a URDF names its meshes relative to itself or by
``package://``, so a copy elsewhere would lose them. Paths inside example-robot-data are stored
relative to its ``share`` folder (``erd:<path>``) and so survive a reinstall or another machine; any
other path is stored absolute. The sphere file is copied (it is the field's collision model, and its
sha256 is what checkpoints and datasets are checked against).
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from .._io import atomic_write_json, file_sha256, read_json
from ..errors import FileFormatError, MissingFileError, RobotModelError
from .urdf import example_robot_data_dir, robot_from_urdf

BUNDLE = "robot.json"
SPHERES = "spheres.yaml"
FORMAT = "cssdf-robot/1"
_ERD = "erd:"


def portable_path(path: str | os.PathLike | None) -> str | None:
    """``erd:<path>`` inside example-robot-data (survives a reinstall or another node), else absolute."""
    if path is None:
        return None
    path = Path(path).resolve()
    try:
        return _ERD + str(path.relative_to(example_robot_data_dir().resolve()))
    except (ValueError, MissingFileError):
        return str(path)


def resolved_path(ref: str | None) -> str | None:
    """The file a ``portable_path`` reference names on this machine."""
    if ref is None or not ref.startswith(_ERD):
        return ref
    return str(example_robot_data_dir() / ref[len(_ERD) :])


def is_bundle(path: str | os.PathLike) -> bool:
    path = Path(path)
    return (path / BUNDLE).is_file() or (path.name == BUNDLE and path.is_file())


def write_bundle(folder: str | os.PathLike, robot) -> Path:
    """Writes ``folder/robot.json`` and copies the robot's sphere file to ``folder/spheres.yaml``."""
    desc = robot.description
    if desc.urdf is None or desc.spheres is None:
        raise RobotModelError(
            f"robot '{robot.name}' has no URDF or sphere file to bundle (an analytic robot is registered by name)"
        )
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    dest = folder / SPHERES
    if Path(desc.spheres).resolve() != dest.resolve():
        tmp = dest.with_name(dest.name + ".tmp")
        shutil.copyfile(desc.spheres, tmp)
        os.replace(tmp, dest)
    doc = {
        "format": FORMAT,
        "name": robot.name,
        "urdf": portable_path(desc.urdf),
        "srdf": portable_path(desc.srdf),
        "spheres": SPHERES,
        "spheres_sha256": file_sha256(dest),
        "locked_joints": dict(desc.locked_joints),
    }
    atomic_write_json(folder / BUNDLE, doc)
    return folder / BUNDLE


def load_bundle(path: str | os.PathLike):
    """The robot a bundle folder (or its ``robot.json``) describes; its sphere file must be the one
    recorded (a changed file would silently change the collision model under a trained field)."""
    path = Path(path)
    jpath = path if path.name == BUNDLE else path / BUNDLE
    if not jpath.is_file():
        raise MissingFileError(f"no robot bundle at {path}: {BUNDLE} not found")
    doc = read_json(jpath, "robot bundle ")
    if doc.get("format") != FORMAT:
        raise FileFormatError(f"robot bundle {jpath} has format {doc.get('format')!r}, expected {FORMAT!r}")
    spheres = jpath.parent / doc["spheres"]
    if not spheres.is_file():
        raise MissingFileError(f"robot bundle {jpath}: sphere file {spheres} not found")
    if file_sha256(spheres) != doc["spheres_sha256"]:
        raise FileFormatError(f"robot bundle {jpath}: sphere file {spheres} differs from the one recorded (sha256)")
    return robot_from_urdf(
        resolved_path(doc["urdf"]),
        srdf=resolved_path(doc["srdf"]),
        spheres=spheres,
        name=doc["name"],
        locked=doc.get("locked_joints") or None,
    )


__all__ = ["BUNDLE", "is_bundle", "write_bundle", "load_bundle", "portable_path", "resolved_path"]
