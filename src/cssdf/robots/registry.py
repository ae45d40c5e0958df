"""``load_robot``: registered robots by name, a robot bundle, or any URDF (+SRDF) by path
(``robot_from_urdf``, robots/urdf.py, re-exported here)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Callable

from ..errors import InvalidInputError, RobotModelError, UnknownRobotError
from .bundle import is_bundle, load_bundle
from .planar import planar2
from .robot import Robot
from .urdf import example_robot_data_dir, robot_from_urdf

ASSETS = Path(__file__).parent / "assets"

# Fingers fixed fully open (0.04 m each): the widest envelope of the hand, as in pre-grasp planning;
# the MotionBenchMaker and robometrics problems plan with an open gripper too.
PANDA_FINGER_OPENING = 0.04


PANDA_LOCKED = {"panda_finger_joint1": PANDA_FINGER_OPENING, "panda_finger_joint2": PANDA_FINGER_OPENING}


def _panda_dir() -> Path:
    return example_robot_data_dir() / "example-robot-data" / "robots" / "panda_description"


def _ur5_dir() -> Path:
    return example_robot_data_dir() / "example-robot-data" / "robots" / "ur_description"


def registered_urdf(name_or_urdf: str) -> tuple[str, dict[str, float]]:
    """The URDF path and locked joints a registered name stands for (a path passes through)."""
    if name_or_urdf == "panda":
        return str(_panda_dir() / "urdf" / "panda.urdf"), dict(PANDA_LOCKED)
    if name_or_urdf == "ur5":
        return str(_ur5_dir() / "urdf" / "ur5_robot.urdf"), {}
    if name_or_urdf in REGISTRY:
        raise RobotModelError(f"robot '{name_or_urdf}' has no URDF")
    return name_or_urdf, {}


def _panda(srdf: str | os.PathLike | None = None, spheres: str | os.PathLike | None = None) -> Robot:
    base = _panda_dir()
    return robot_from_urdf(
        base / "urdf" / "panda.urdf",
        srdf=srdf or base / "srdf" / "panda.srdf",
        spheres=spheres or ASSETS / "panda.spheres.yaml",
        name="panda",
        locked=dict(PANDA_LOCKED),
    )


def _planar2(srdf: str | os.PathLike | None = None, spheres: str | os.PathLike | None = None) -> Robot:
    if srdf is not None or spheres is not None:
        raise RobotModelError("robot 'planar2' is analytic: it takes no SRDF or sphere file")
    return planar2()


def _ur5(srdf: str | os.PathLike | None = None, spheres: str | os.PathLike | None = None) -> Robot:
    """The UR5 of example-robot-data (``ur5_robot.urdf`` + ``ur5.srdf``) with the spheres its shipped
    field was built with (``cssdf build``: results/model_ur5.md)."""
    base = _ur5_dir()
    return robot_from_urdf(
        base / "urdf" / "ur5_robot.urdf",
        srdf=srdf or base / "srdf" / "ur5.srdf",
        spheres=spheres or ASSETS / "ur5.spheres.yaml",
        name="ur5",
    )


REGISTRY: dict[str, Callable[..., Robot]] = {"planar2": _planar2, "panda": _panda, "ur5": _ur5}


def robot_names() -> list[str]:
    return sorted(REGISTRY)


def load_robot(
    name_or_urdf: str | os.PathLike,
    srdf: str | os.PathLike | None = None,
    spheres: str | os.PathLike | None = None,
) -> Robot:
    """A registered robot (``"planar2"``, ``"panda"``, ``"ur5"``), a robot bundle folder (what
    ``cssdf build`` writes beside a field: robots/bundle.py), or a robot built from a URDF path.

    A URDF needs its sphere file (``spheres``): fit it once with ``cssdf spherize`` (geometry/spherize.py).
    """
    if not isinstance(name_or_urdf, (str, os.PathLike)):
        raise InvalidInputError(
            f"load_robot takes a robot's name ({', '.join(sorted(REGISTRY))}) or a URDF / bundle path, "
            f"got {type(name_or_urdf).__name__}"
        )
    key = str(name_or_urdf)
    if key in REGISTRY:
        return REGISTRY[key](srdf=srdf, spheres=spheres)
    if is_bundle(key):  # a built field's folder (cssdf build): robot.json + its sphere file
        if srdf is not None or spheres is not None:
            raise RobotModelError(f"{key} is a robot bundle: its SRDF and sphere file are fixed, pass neither")
        return load_bundle(key)
    if Path(key).suffix == ".urdf":
        return robot_from_urdf(key, srdf=srdf, spheres=spheres)
    raise UnknownRobotError(
        f"unknown robot '{key}': valid names are {', '.join(robot_names())}, "
        "or a path to a .urdf file or a robot bundle folder"
    )
