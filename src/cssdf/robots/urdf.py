"""Building a kinematic chain and collision geometry from a URDF with pinocchio, and the robot a URDF and
its sphere file make (``robot_from_urdf``).

Joints listed in ``locked`` are frozen at the given value (pinocchio's reduced model); every other
1-DoF joint is actuated. Continuous joints become revolute joints limited to [-pi, pi].
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._io import file_sha256
from ..errors import FileFormatError, MissingFileError, RobotModelError
from .chain import Chain, JointSpec
from .frames import urdf_frames
from .robot import LinkInfo, Robot, RobotDescription, sphere_pairs
from .sphere_file import read_spheres
from .srdf import read_srdf


def example_robot_data_dir() -> Path:
    """The ``share`` folder holding ``example-robot-data`` (a data-only cmeel package)."""
    for entry in sys.path:
        share = Path(entry) / "cmeel.prefix" / "share"
        if (share / "example-robot-data" / "robots").is_dir():
            return share
    raise MissingFileError("example-robot-data is not installed: pip install 'example-robot-data==6.0.*'")


@dataclass
class UrdfModel:
    """The reduced pinocchio model, its collision geometry, and cssdf's view of them."""

    model: object  # pinocchio.Model with the locked joints removed
    geom: object  # pinocchio.GeometryModel (collision)
    chain: Chain
    links: list[LinkInfo]
    T_joint_link: dict[str, np.ndarray]  # link frame in its body's joint frame (4x4)
    lower: np.ndarray
    upper: np.ndarray
    q_full_locked: np.ndarray  # reference configuration of the full model used for locking


def _package_dirs(urdf: Path) -> list[str]:
    dirs = [str(p) for p in urdf.resolve().parents]
    try:
        dirs.insert(0, str(example_robot_data_dir()))
    except MissingFileError:
        pass
    return dirs


def _joint_spec(pin, model, jid: int) -> tuple[JointSpec, float, float]:
    joint = model.joints[jid]
    name = model.names[jid]
    if joint.nv != 1:
        raise RobotModelError(
            f"joint '{name}' ({joint.shortname()}) has {joint.nv} DoF: only 1-DoF joints are supported"
        )
    data = joint.createData()
    q0 = np.array([1.0, 0.0]) if joint.nq == 2 else np.zeros(1)
    joint.calc(data, q0)
    S = np.asarray(data.S).reshape(6)  # pinocchio: linear part first, then angular
    lin, ang = S[:3], S[3:]
    kind, axis = ("revolute", ang) if np.linalg.norm(ang) > 0.5 else ("prismatic", lin)
    if joint.nq == 2:
        lo, hi = -np.pi, np.pi
    else:
        lo, hi = float(model.lowerPositionLimit[joint.idx_q]), float(model.upperPositionLimit[joint.idx_q])
    spec = JointSpec(
        name=name,
        kind=kind,
        axis=tuple(float(a) for a in axis / np.linalg.norm(axis)),
        parent=int(model.parents[jid]) - 1,
        T_parent_joint=np.asarray(model.jointPlacements[jid].homogeneous),
    )
    return spec, lo, hi


def load_urdf_model(urdf: str | os.PathLike, locked: dict[str, float] | None = None) -> UrdfModel:
    import pinocchio as pin

    urdf = Path(urdf)
    if not urdf.is_file():
        raise MissingFileError(f"URDF file not found: {urdf}")
    try:
        full = pin.buildModelFromUrdf(str(urdf))
    except ValueError as exc:
        raise FileFormatError(f"URDF file {urdf} could not be parsed: {exc}") from exc
    try:
        geom_full = pin.buildGeomFromUrdf(full, str(urdf), pin.GeometryType.COLLISION, package_dirs=_package_dirs(urdf))
    except ValueError as exc:
        msg = str(exc)
        if "could not be found" in msg:
            raise MissingFileError(f"URDF {urdf}: {msg}") from exc
        raise FileFormatError(f"URDF {urdf}: collision geometry could not be loaded: {msg}") from exc

    locked = dict(locked or {})
    q_ref = pin.neutral(full)
    lock_ids = []
    for name, value in locked.items():
        if not full.existJointName(name):
            raise RobotModelError(f"cannot lock joint '{name}': URDF {urdf.name} has no such joint")
        jid = full.getJointId(name)
        q_ref[full.joints[jid].idx_q] = value
        lock_ids.append(jid)
    model, geom = pin.buildReducedModel(full, geom_full, lock_ids, q_ref) if lock_ids else (full, geom_full)

    specs, lower, upper = [], [], []
    for jid in range(1, model.njoints):
        spec, lo, hi = _joint_spec(pin, model, jid)
        specs.append(spec)
        lower.append(lo)
        upper.append(hi)
    if not specs:
        raise RobotModelError(f"URDF {urdf.name} has no actuated joint left")

    links, T_joint_link = [], {}
    for frame in model.frames:
        if frame.type == pin.FrameType.BODY:
            links.append(LinkInfo(name=frame.name, body=int(frame.parentJoint) - 1))
            T_joint_link[frame.name] = np.asarray(frame.placement.homogeneous)
    return UrdfModel(
        model=model,
        geom=geom,
        chain=Chain(specs),
        links=links,
        T_joint_link=T_joint_link,
        lower=np.asarray(lower),
        upper=np.asarray(upper),
        q_full_locked=np.asarray(q_ref),
    )


def robot_from_urdf(
    urdf: str | os.PathLike,
    srdf: str | os.PathLike | None = None,
    spheres: str | os.PathLike | None = None,
    name: str | None = None,
    locked: dict[str, float] | None = None,
) -> Robot:
    """The robot a URDF (+ SRDF) describes, with the spheres of its sphere file as its collision model."""
    um = load_urdf_model(urdf, locked=locked)
    sr = read_srdf(srdf)
    name = name or Path(urdf).stem
    if spheres is None:
        # spheres are the robot's collision model, and checkpoints are checked against their file's hash:
        # they are fitted once, by the geometry stage, and saved, not refitted silently at every load
        raise MissingFileError(
            f"robot '{name}' has no sphere file: fit one with `cssdf spherize {urdf} --out {name}_spheres.yaml` "
            f"and pass spheres='{name}_spheres.yaml'"
        )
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
        frames=urdf_frames(um.model),
    )


def _home(um, states: dict[str, dict[str, float]]) -> np.ndarray:
    """The SRDF ``default`` state (else its first state) for the actuated joints, else 0 clipped to limits."""
    names = [j.name for j in um.chain.joints]
    state = states.get("default") or next(iter(states.values()), {})
    home = np.array([state.get(n, 0.0) for n in names])
    return np.clip(home, um.lower, um.upper)
