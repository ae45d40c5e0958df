"""``load_robot``: registered robots by name, or any URDF (+SRDF) by path."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Callable

import numpy as np

from ..errors import InvalidInputError, MissingFileError, RobotModelError, UnknownRobotError
from .planar import planar2
from .robot import Robot, RobotDescription, sphere_pairs
from .._io import file_sha256
from .sphere_file import read_spheres
from .srdf import read_srdf
from .urdf import example_robot_data_dir, load_urdf_model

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
    return robot_from_urdf(base / "urdf" / "ur5_robot.urdf", srdf=srdf or base / "srdf" / "ur5.srdf",
                           spheres=spheres or ASSETS / "ur5.spheres.yaml", name="ur5")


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
        raise InvalidInputError(f"load_robot takes a robot's name ({', '.join(sorted(REGISTRY))}) or a URDF / bundle path, "
                                f"got {type(name_or_urdf).__name__}")
    key = str(name_or_urdf)
    if key in REGISTRY:
        return REGISTRY[key](srdf=srdf, spheres=spheres)
    from .bundle import is_bundle, load_bundle

    if is_bundle(key):  # a built field's folder (cssdf build): robot.json + its sphere file
        if srdf is not None or spheres is not None:
            raise RobotModelError(f"{key} is a robot bundle: its SRDF and sphere file are fixed, pass neither")
        return load_bundle(key)
    if Path(key).suffix == ".urdf":
        return robot_from_urdf(key, srdf=srdf, spheres=spheres)
    raise UnknownRobotError(f"unknown robot '{key}': valid names are {', '.join(robot_names())}, or a path to a .urdf file or a robot bundle folder")


def robot_from_urdf(
    urdf: str | os.PathLike,
    srdf: str | os.PathLike | None = None,
    spheres: str | os.PathLike | None = None,
    name: str | None = None,
    locked: dict[str, float] | None = None,
) -> Robot:
    um = load_urdf_model(urdf, locked=locked)
    sr = read_srdf(srdf)
    name = name or Path(urdf).stem
    if spheres is None:
        # spheres are the robot's collision model, and checkpoints are checked against their file's hash:
        # they are fitted once, by the geometry stage, and saved, not refitted silently at every load
        raise MissingFileError(f"robot '{name}' has no sphere file: fit one with `cssdf spherize {urdf} --out {name}_spheres.yaml` "
                               f"and pass spheres='{name}_spheres.yaml'")
    per_link = read_spheres(spheres)
    sha = file_sha256(spheres)
    link_index = {link.name: i for i, link in enumerate(um.links)}
    sphere_link, local, radius = [], [], []
    for link, rows in per_link.items():
        if link not in link_index:
            raise RobotModelError(f"sphere file names link '{link}' that robot '{name}' does not have")
        T = um.T_joint_link[link]
        sphere_link += [link_index[link]] * len(rows)
        local.append(rows[:, :3] @ T[:3, :3].T + T[:3, 3])
        radius.append(rows[:, 3])
    sphere_link = np.asarray(sphere_link)
    home = _home(um, sr.states)
    return Robot(
        name=name,
        chain=um.chain,
        links=um.links,
        lower=um.lower,
        upper=um.upper,
        sphere_link=sphere_link,
        sphere_local=np.concatenate(local),
        sphere_radius=np.concatenate(radius),
        self_collision_pairs=sphere_pairs(sphere_link, um.links, um.chain, sr.disabled),
        home=home,
        description=RobotDescription(
            urdf=str(urdf),
            srdf=None if srdf is None else str(srdf),
            spheres=None if spheres is None else str(spheres),
            spheres_sha256=sha,
            locked_joints=dict(locked or {}),
        ),
        urdf_model=um,  # the exact checker judges against the same pinocchio model
        srdf=sr,
    )


def _home(um, states: dict[str, dict[str, float]]) -> np.ndarray:
    """The SRDF ``default`` state (else its first state) for the actuated joints, else 0 clipped to limits."""
    names = [j.name for j in um.chain.joints]
    state = states.get("default") or next(iter(states.values()), {})
    home = np.array([state.get(n, 0.0) for n in names])
    return np.clip(home, um.lower, um.upper)
