"""The planar 2-link arm of the paper's 2-D experiments.

Two revolute links of 3.0 m about z (reach 6 m, so the paper's 12 x 12 m workspace is [-6, 6]^2), joint
limits [-pi, pi]^2. Each link *is* a row of 16 circles of radius 0.2 m spaced 0.2 m from joint to tip:
the circles are the geometry, so the exact checker for this robot is analytic and equals the sphere model.

Self-collision: the two links are adjacent, and excluding every adjacent pair (the rule for URDF arms)
would make folding the arm back onto itself free. Here circle pairs of link 1 and link 2 are checked when
both centres lie at least ``ELBOW_CLEARANCE`` from the elbow; closer pairs overlap at any fold and are the
joint itself. With 0.6 m the arm self-collides for |q2| > ~2.46 rad (folded within ~0.68 rad of pi).
"""

from __future__ import annotations

import numpy as np

from .chain import Chain, JointSpec
from .frames import Frame, link_frames
from .robot import LinkInfo, Robot, RobotDescription

LINK_LENGTH = 3.0
CIRCLE_RADIUS = 0.2
CIRCLES_PER_LINK = 16
ELBOW_CLEARANCE = 0.6
WORKSPACE_MARGIN = 0.3  # bounds [-6.5, 6.5]^2: the 6.2 m reach (tip circle included) plus 0.3 m


def _translation(x: float) -> np.ndarray:
    T = np.eye(4)
    T[0, 3] = x
    return T


def planar2() -> Robot:
    chain = Chain(
        [
            JointSpec("joint1", "revolute", (0.0, 0.0, 1.0), -1, np.eye(4)),
            JointSpec("joint2", "revolute", (0.0, 0.0, 1.0), 0, _translation(LINK_LENGTH)),
        ]
    )
    links = [LinkInfo("link1", 0), LinkInfo("link2", 1)]
    xs = np.linspace(0.0, LINK_LENGTH, CIRCLES_PER_LINK)
    local = np.concatenate([np.stack([xs, 0 * xs, 0 * xs], 1)] * 2)
    sphere_link = np.repeat([0, 1], CIRCLES_PER_LINK)
    # distance of each circle from the elbow: link 1 measures back from its tip, link 2 forward from its root
    from_elbow = np.concatenate([LINK_LENGTH - xs, xs])
    far = np.flatnonzero(from_elbow >= ELBOW_CLEARANCE - 1e-9)
    pairs = np.array([(a, b) for a in far if sphere_link[a] == 0 for b in far if sphere_link[b] == 1])
    return Robot(
        name="planar2",
        chain=chain,
        links=links,
        lower=np.full(2, -np.pi),
        upper=np.full(2, np.pi),
        sphere_link=sphere_link,
        sphere_local=local,
        sphere_radius=np.full(2 * CIRCLES_PER_LINK, CIRCLE_RADIUS),
        self_collision_pairs=pairs,
        home=np.zeros(2),
        workspace_dim=2,
        workspace_margin=WORKSPACE_MARGIN,
        description=RobotDescription(),
        frames=link_frames(links) | {"tip": Frame("tip", 1, _translation(LINK_LENGTH))},
        tool_frame="tip",
    )
