"""Is a joint-space path collision-free? What every planner checks before it reports a success.

A path is the straight-line interpolation between consecutive waypoints ``(K, dof)``. Two arguments,
either of which shows a segment free (docs/planning.md):

- **certified** (``certified_segments``): on the conservative sphere model, a segment of length L whose
  end configurations are inside the limits and whose ends are each far enough in joint motion from
  touching (per moving sphere and obstacle, ``lower_a(g_a) + lower_b(g_b) > L``: the motion each end
  needs to close its clearance, rules/culling.py's bound with the sphere's speed at that end; ``g_a +
  g_b > pair_lip_k L`` per checked sphere pair) cannot collide anywhere along it: no sampling, the
  whole segment;
- **sampled** (``verify_path`` on the segments the certificate leaves): states at ``resolution`` rad or
  finer, each inside the joint limits, free of self-collision and free of the obstacles by the exact
  checker (the scene's primitives when a scene is given, else the cloud against the robot's meshes),
  in order and in chunks, so a bad path stops at its first bad chunk. Between the sampled states (at
  most ``resolution`` apart) the motion is not bounded.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

import torch

from .._arrays import as_configurations, as_points
from ..errors import InvalidInputError, ShapeError
from ..field.rules.culling import CullingBounds
from ..groundtruth.bounds import kinematic_bounds
from ..robots.motion import densify

DEFAULT_RESOLUTION = 0.01  # rad between checked states
CHUNK = 512  # states per checker call
# m: how far the collision hulls may reach beyond the spheres (the fitter's tested bound, docs/robots.md
# "Spheres from meshes"); the certificate takes it off every sphere's clearance
PROTRUSION = 1e-3


@dataclass(frozen=True)
class PathCheck:
    """``ok``; ``first_bad_segment``: the index k of the first segment (waypoints k -> k + 1; 0 for a
    one-waypoint path) with a bad state, -1 when ok; ``reason``: "" or one of "joint limits",
    "self-collision", "obstacle"; ``states_checked``: how many states the exact checker saw;
    ``segments_certified``: how many segments the sphere-model certificate showed free (not sampled)."""

    ok: bool
    first_bad_segment: int
    reason: str
    states_checked: int
    segments_certified: int = 0


def verify_path(
    checker,
    waypoints: Any,
    scene=None,
    points: Any = None,
    resolution: float = DEFAULT_RESOLUTION,
    certify: bool = True,
    checks=None,
) -> PathCheck:
    """``checker``: an ``ExactChecker``; ``waypoints (K, dof)``; ``scene`` (a ``Scene``) or ``points (N,
    dim)`` (the obstacle cloud in the robot's base frame), or neither (limits and self-collision only).
    ``certify``: segments the sphere-model certificate shows free are not sampled. ``checks``: the compiled
    sphere-model checks of the same obstacles (planning/sphere_checks.py ``SphereChecks``), whose
    certificate (conservative advancement along each segment) then replaces ``certified_segments``."""
    robot = checker.robot
    qt, kind = as_configurations(waypoints, robot.dof, "waypoints")
    if kind.squeeze:
        raise ShapeError(f"waypoints must have shape (K, {robot.dof}), got one configuration ({robot.dof},)")
    if isinstance(resolution, bool) or not isinstance(resolution, (int, float)) or not resolution > 0:
        raise InvalidInputError(f"resolution must be a number > 0 (rad), got {resolution!r}")
    if scene is not None and points is not None:
        raise InvalidInputError("give the obstacles as a scene or as points, not both")
    if checks is not None and (checks.robot is not robot or checks.fixed_links != checker.fixed_links):
        raise InvalidInputError("checks must be built for the checker's robot with its fixed_links")
    cloud = None if points is None else as_points(points, robot.workspace_dim)[0].double().numpy()
    w = qt.double().numpy()
    states, segment = densify(w, float(resolution))
    certified = np.zeros(max(len(w) - 1, 0), dtype=bool)
    if certify and len(w) > 1:
        certified = (
            checks.segments_free(w)
            if checks is not None
            else certified_segments(robot, w, scene=scene, points=cloud, fixed_links=checker.fixed_links)
        )
        keep = ~certified[segment]  # a certified segment is free end to end: none of its states needs the checker
        states, segment = states[keep], segment[keep]
    for a in range(0, len(states), CHUNK):
        q, seg = states[a : a + CHUNK], segment[a : a + CHUNK]
        for reason, bad in (
            ("joint limits", lambda x: ~np.asarray(robot.within_limits(x))),
            ("self-collision", lambda x: np.asarray(checker.self_collision(x))),
            ("obstacle", lambda x: _obstacle(checker, x, scene, cloud)),
        ):
            hit = np.flatnonzero(bad(q))
            if hit.size:
                return PathCheck(False, int(seg[hit[0]]), reason, a + int(hit[0]) + 1, int(certified.sum()))
    return PathCheck(True, -1, "", len(states), int(certified.sum()))


def certified_segments(
    robot,
    waypoints: np.ndarray,
    scene=None,
    points: np.ndarray | None = None,
    fixed_links: bool = False,
    chunk: int = 64,
) -> np.ndarray:
    """``(K - 1,)`` bool: segment k is free of collision along its whole length on the sphere model
    (module doc; docs/planning.md). ``waypoints (K, dof)`` float64; obstacles as a ``scene`` (exact
    signed distances of its primitives) or ``points (N, dim)``; ``fixed_links=False`` leaves the links no
    joint moves out of the obstacle test, as the exact checker does."""
    kb = kinematic_bounds(robot)
    w = torch.as_tensor(waypoints, dtype=torch.float64)
    K = len(w)
    if K < 2:
        return np.zeros(0, dtype=bool)
    L = torch.linalg.vector_norm(w[1:] - w[:-1], dim=1)  # (K-1,)
    within = torch.as_tensor(robot.within_limits(w))
    ok = (within[1:] & within[:-1]).numpy().copy()  # the joint box is convex: ends inside, segment inside
    dim = robot.workspace_dim
    spheres = robot.spheres_3d(w)  # (K, S, 4)
    centres, radius = spheres[..., :dim], spheres[0, :, 3]
    pairs = robot.self_collision_pairs.reshape(-1, 2)
    if len(pairs):
        g = (
            torch.linalg.vector_norm(centres[:, pairs[:, 0]] - centres[:, pairs[:, 1]], dim=-1)
            - radius[pairs[:, 0]]
            - radius[pairs[:, 1]]
            - 2 * PROTRUSION
        )
        pair_lip = torch.as_tensor(kb.pair_lip, dtype=torch.float64)
        ok &= ((g[1:] + g[:-1]) > pair_lip * L[:, None]).all(1).numpy()
    checked = (robot.sphere_body >= 0) if not fixed_links else torch.ones(robot.num_spheres, dtype=torch.bool)
    s_idx = checked.nonzero()[:, 0]
    inv_lip = 1.0 / torch.as_tensor(kb.lip, dtype=torch.float64)[s_idx]  # base-fixed spheres do not move: lip 1e-9
    growth = torch.as_tensor(kb.growths, dtype=torch.float64)[s_idx]  # (S', 2)
    cloud = None if points is None or not len(points) else torch.as_tensor(points, dtype=torch.float64)
    if scene is None and cloud is None:
        return ok
    speed = CullingBounds.speeds(robot.sphere_jacobian(w)[:, s_idx])  # (K, S', 2): each sphere's speeds, each waypoint
    for a in range(0, K - 1, chunk):  # segments a .. b-1 use waypoints a .. b
        b = min(K - 1, a + chunk)
        c = centres[a : b + 1, s_idx]  # (m + 1, S', dim)
        A = speed[a : b + 1]
        if scene is not None:
            gap = (
                torch.as_tensor(scene.sdf(c.reshape(-1, dim).numpy())).reshape(c.shape[:2]) - radius[s_idx] - PROTRUSION
            )
            need = CullingBounds.lower(gap, inv_lip, A, growth)  # (m + 1, S'): joint motion to close each gap
            ok[a:b] &= ((need[1:] + need[:-1]) > L[a:b, None]).all(1).numpy()
        else:
            gap = (
                torch.cdist(c.reshape(-1, dim), cloud).reshape(*c.shape[:2], -1) - (radius[s_idx] + PROTRUSION)[:, None]
            )  # (m + 1, S', N)
            need = CullingBounds.lower(gap, inv_lip[:, None], A[:, :, None], growth[:, None])
            ok[a:b] &= ((need[1:] + need[:-1]) > L[a:b, None, None]).all(2).all(1).numpy()
    return ok


def _obstacle(checker, q: np.ndarray, scene, cloud: np.ndarray | None) -> np.ndarray:
    if scene is not None:
        return np.asarray(checker.scene_collision(q, scene))
    if cloud is not None and len(cloud):
        return np.asarray(checker.points_collision(q, cloud))
    return np.zeros(len(q), dtype=bool)
