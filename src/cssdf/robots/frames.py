"""Named frames on a robot (links, joints, tool points) and the tool frame a pose goal refers to.

A ``Frame`` is rigid on one chain body: ``body`` the chain joint whose frame carries it (-1: the fixed
base) and ``placement`` its 4x4 pose in that joint's frame. URDF robots have every frame of the reduced
pinocchio model (links and joints, the locked joints' links included); ``planar2`` has its two links and
``tip``, the end of link 2.

The tool frame (what ``cssdf.ik`` and a pose goal mean by default): the registered robots name theirs
(``TOOL_FRAMES``: the Panda's ``panda_hand_tcp`` between the open fingers, the UR5's ``tool0``); any other
URDF uses its last link frame carried by the last joint of the chain (its leaf).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InvalidInputError

TOOL_FRAMES = {"panda": "panda_hand_tcp", "ur5": "tool0", "planar2": "tip"}


@dataclass(frozen=True)
class Frame:
    """``name``; ``body`` (-1: the base); ``placement (4, 4)``: the frame in its body's joint frame."""

    name: str
    body: int
    placement: np.ndarray


def urdf_frames(model) -> dict[str, Frame]:
    """Every frame of a pinocchio model (the reduced one: locked joints' frames hang on their body)."""
    out: dict[str, Frame] = {}
    for f in model.frames:
        if f.name == "universe" or f.name in out:
            continue
        out[f.name] = Frame(f.name, int(f.parentJoint) - 1, np.asarray(f.placement.homogeneous, dtype=np.float64))
    return out


def link_frames(links) -> dict[str, Frame]:
    """Frames at the links' joint frames (robots described without a URDF)."""
    return {link.name: Frame(link.name, link.body, np.eye(4)) for link in links}


def default_tool_frame(name: str, frames: dict[str, Frame], links, dof: int) -> str:
    """The registered robot's tool frame, else the last link on the last joint, else the last link."""
    if name in TOOL_FRAMES and TOOL_FRAMES[name] in frames:
        return TOOL_FRAMES[name]
    leaf = [link.name for link in links if link.body == dof - 1 and link.name in frames]
    return leaf[-1] if leaf else links[-1].name


def resolve_frame(robot, frame: str | None) -> Frame:
    """``frame`` by name (None: the robot's tool frame); an unknown name lists the valid ones."""
    if frame is None:
        return robot.frames[robot.tool_frame]
    if not isinstance(frame, str):
        raise InvalidInputError(f"frame must be a frame's name (str) or None, got {type(frame).__name__}")
    if frame not in robot.frames:
        raise InvalidInputError(
            f"robot '{robot.name}' has no frame '{frame}'; valid frames: {', '.join(robot.frames)} "
            f"(tool frame: {robot.tool_frame})"
        )
    return robot.frames[frame]
