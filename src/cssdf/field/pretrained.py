"""Shipped pretrained fields and ``load_field(name_or_path)``."""

from __future__ import annotations

import os
from pathlib import Path

from ..errors import InvalidInputError, MissingFileError, UnknownRobotError
from ..net.checkpoint import load_checkpoint, read_meta
from ..robots.bundle import is_bundle
from ..robots.registry import load_robot
from .distance_field import DistanceField

PRETRAINED_DIR = Path(__file__).parent / "pretrained"


def pretrained_names() -> list[str]:
    return (
        sorted(p.name for p in PRETRAINED_DIR.iterdir() if (p / "model.json").exists())
        if PRETRAINED_DIR.exists()
        else []
    )


def load_field(name_or_path: str | os.PathLike, robot=None) -> DistanceField:
    """A shipped field by robot name (``"planar2"``, ``"panda"``, ``"ur5"``) or a checkpoint folder / JSON
    path (a folder ``cssdf build`` wrote carries its robot: robots/bundle.py).

    ``robot`` defaults to the registered robot the checkpoint names; a checkpoint trained for another
    robot or sphere set raises :class:`~cssdf.errors.RobotModelError`.
    """
    if not isinstance(name_or_path, (str, os.PathLike)):
        raise InvalidInputError(
            f"load_field takes a shipped field's name ({', '.join(pretrained_names())}) or a checkpoint path, "
            f"got {type(name_or_path).__name__}"
        )
    key = str(name_or_path)
    if key in pretrained_names():
        path = PRETRAINED_DIR / key
    elif Path(key).exists():
        path = Path(key)
    elif os.sep in key or key.endswith(".json"):
        raise MissingFileError(f"checkpoint {key} not found")
    else:
        raise UnknownRobotError(
            f"no pretrained field '{key}': shipped are {', '.join(pretrained_names()) or 'none'}, "
            "or give a checkpoint path"
        )
    if robot is None:
        folder = path if path.is_dir() else path.parent
        # a built field carries its robot (cssdf build writes the bundle; it wins over a registered
        # robot of the same name, whose spheres may differ); else the registered robot it names
        robot = load_robot(folder if is_bundle(folder) else read_meta(path)["robot"])
    model, meta = load_checkpoint(path, robot=robot)
    return DistanceField(model, robot, meta)
