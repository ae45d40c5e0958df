"""``ExactChecker``: the judge every learned answer is measured against.

URDF robots: pinocchio kinematics and coal collision/distance on the convex hulls of the collision
geometry (real penetration depths), with the same link-pair rules as the sphere model (same body,
adjacent bodies and SRDF-disabled pairs are not checked). ``planar2``: its circles are its geometry, so
the check is analytic. The checker loops over configurations in C++ (pinocchio) or vectorised numpy; it
is never used by the learned model at query time.
"""

from __future__ import annotations

import dataclasses
import hashlib
from typing import Any

import numpy as np
import torch
from scipy.spatial import cKDTree

from .._arrays import as_configurations, as_points
from ..errors import InvalidInputError
from ..robots.robot import Robot
from ..scenes.primitives import Box, Cylinder, Pose, Sphere
from ..scenes.scene import Scene
from .hulls import robot_hulls


BALL_FROM = 256  # points: a larger cloud is cut to each hull's bounding ball first (_MeshChecker.points_inside)


class ExactChecker:
    """Exact collision queries for ``robot``; answers follow the caller's array type like ``Robot``.

    ``fixed_links=False`` (default): the links no joint moves (the base link and links fixed to it) are
    not checked against obstacles or points -- they are the robot's mount, and a stand or table under
    the base touches them by construction (MoveIt's allowed-collision entries for the mounting,
    docs/robots.md "Mounts"). ``True`` checks them too. Self-collision is unaffected.
    """

    def __init__(self, robot: Robot, fixed_links: bool = False) -> None:
        if not isinstance(robot, Robot):
            raise InvalidInputError(
                f"ExactChecker takes a cssdf Robot (cssdf.load_robot({robot!r}) if that is its name), "
                f"got {type(robot).__name__}"
            )
        if not isinstance(fixed_links, bool):
            raise InvalidInputError(f"fixed_links must be True or False, got {fixed_links!r}")
        self.robot = robot
        self.fixed_links = fixed_links
        um = robot.urdf_model
        self._impl = _MeshChecker(robot, um, fixed_links) if um is not None else _SphereChecker(robot, fixed_links)

    def self_collision(self, q: Any) -> Any:
        """``(B,)`` bool: two checked links' geometry intersects."""
        qt, kind = as_configurations(q, self.robot.dof)
        return kind.out(torch.as_tensor(self._impl.self_collision(qt.double().numpy())))

    def points_collision(self, q: Any, points: Any) -> Any:
        """``(B,)`` bool: some point of ``points: (N, dim)`` lies inside the robot's geometry."""
        qt, kind = as_configurations(q, self.robot.dof)
        p, _ = as_points(points, self.robot.workspace_dim)
        return kind.out(torch.as_tensor(self._impl.points_inside(qt.double().numpy(), p.double().numpy()).any(-1)))

    def points_inside(self, q: Any, points: Any) -> Any:
        """``(B, N)`` bool: which points lie inside the robot's geometry."""
        qt, kind = as_configurations(q, self.robot.dof)
        p, _ = as_points(points, self.robot.workspace_dim)
        return kind.out(torch.as_tensor(self._impl.points_inside(qt.double().numpy(), p.double().numpy())))

    def scene_collision(self, q: Any, scene: Scene) -> Any:
        """``(B,)`` bool: the robot intersects an obstacle of ``scene``."""
        qt, kind = as_configurations(q, self.robot.dof)
        self._check_scene(scene)
        return kind.out(
            torch.as_tensor(self._impl.min_distance(qt.double().numpy(), scene, stop_at_collision=True) < 0)
        )

    def min_distance(self, q: Any, scene: Scene) -> Any:
        """``(B,)`` float64 signed distance robot-scene in metres (negative: penetration depth)."""
        qt, kind = as_configurations(q, self.robot.dof)
        self._check_scene(scene)
        return kind.out(torch.as_tensor(self._impl.min_distance(qt.double().numpy(), scene)))

    def _check_scene(self, scene: Scene) -> None:
        if not isinstance(scene, Scene):
            raise InvalidInputError(f"scene must be a cssdf Scene, got {type(scene).__name__}")
        if scene.dim != self.robot.workspace_dim:
            raise InvalidInputError(f"scene is {scene.dim}-D, the robot's workspace is {self.robot.workspace_dim}-D")


class _SphereChecker:
    """Robots whose geometry is exactly their spheres (planar2)."""

    def __init__(self, robot: Robot, fixed_links: bool) -> None:
        self.robot = robot
        self.checked = np.flatnonzero(fixed_links | (robot.sphere_body.numpy() >= 0))  # spheres against obstacles

    def _spheres(self, q: np.ndarray) -> np.ndarray:
        return self.robot.spheres(q)[:, self.checked]

    def self_collision(self, q: np.ndarray) -> np.ndarray:
        return self.robot.self_collision(q)

    def points_inside(self, q: np.ndarray, points: np.ndarray) -> np.ndarray:
        s = self._spheres(q)  # (B, S, dim + 1)
        d = np.linalg.norm(s[:, None, :, :-1] - points[None, :, None, :], axis=-1)  # (B, N, S)
        return (d <= s[:, None, :, -1]).any(-1)

    def min_distance(self, q: np.ndarray, scene: Scene, stop_at_collision: bool = False) -> np.ndarray:
        s = self._spheres(q)
        B, S = s.shape[:2]
        d = scene.sdf(s[..., :-1].reshape(-1, s.shape[-1] - 1)).reshape(B, S) - s[..., -1]
        return d.min(-1)


def _fingerprint(obstacle) -> tuple:
    """Every field of a primitive, arrays by their bytes: equal exactly when the geometry is."""
    out: list = [type(obstacle).__name__]
    for f in dataclasses.fields(obstacle):
        v = getattr(obstacle, f.name)
        if isinstance(v, Pose):
            out += [v.position.tobytes(), v.rotation.tobytes()]
        elif isinstance(v, np.ndarray):
            out.append(v.tobytes())
        else:
            out.append(repr(v))
    return tuple(out)


def _coal_shape(obstacle):
    import coal

    if isinstance(obstacle, Box):
        return coal.Box(*[float(v) for v in obstacle.size])
    if isinstance(obstacle, Sphere):
        return coal.Sphere(float(obstacle.radius))
    if isinstance(obstacle, Cylinder):
        return coal.Cylinder(float(obstacle.radius), float(obstacle.height))
    raise InvalidInputError(f"the mesh checker cannot use a {type(obstacle).__name__}")


class _MeshChecker:
    def __init__(self, robot: Robot, um, fixed_links: bool) -> None:
        import coal
        import pinocchio as pin

        self.pin, self.coal = pin, coal
        self.model = um.model
        self.data = um.model.createData()
        self.hulls = robot_hulls(um)
        # each hull's bounding ball in its joint frame (centre, radius), a hair larger than its farthest vertex
        self.balls = [(h.vertices.mean(0), float(np.linalg.norm(h.vertices - h.vertices.mean(0), axis=1).max()) + 1e-9)
                      for h in self.hulls]  # fmt: skip
        self.gm = pin.GeometryModel()
        for g, h in zip(um.geom.geometryObjects, self.hulls):
            shape = g.geometry
            if isinstance(shape, coal.BVHModelBase):
                shape = shape.clone()
                shape.buildConvexHull(True, "Qt")
                shape = shape.convex
            self.gm.addGeometryObject(pin.GeometryObject(g.name, g.parentJoint, g.parentFrame, g.placement, shape))
        srdf = robot.srdf
        disabled = srdf.disabled if srdf is not None else set()
        parent = {i: j.parent for i, j in enumerate(robot.chain.joints)}
        parent[-1] = -2
        n = len(self.hulls)
        for a in range(n):
            for b in range(a + 1, n):
                ha, hb = self.hulls[a], self.hulls[b]
                if ha.body == hb.body or parent[ha.body] == hb.body or parent[hb.body] == ha.body:
                    continue
                if frozenset((ha.link, hb.link)) in disabled:
                    continue
                self.gm.addCollisionPair(pin.CollisionPair(a, b))
        self.gd = self.gm.createData()
        self.n_robot = n
        self.checked = [a for a in range(n) if fixed_links or self.hulls[a].body >= 0]  # hulls against obstacles
        self._last_tree: tuple | None = None  # (the cloud's shape and hash, its k-d tree)
        self._last_scene: tuple | None = None  # (the obstacles' key, their geometry model and data)

    def self_collision(self, q: np.ndarray) -> np.ndarray:
        pin = self.pin
        out = np.zeros(len(q), dtype=bool)
        for i, qi in enumerate(q):
            out[i] = pin.computeCollisions(self.model, self.data, self.gm, self.gd, qi, True)
        return out

    def points_inside(self, q: np.ndarray, points: np.ndarray) -> np.ndarray:
        """Every point against every checked hull; a cloud of more than ``BALL_FROM`` points is first cut
        to the points inside each hull's bounding ball (its own vertices' ball: exact, no sphere model): a
        configuration then costs its ball queries and the points near the arm, and the cloud's k-d tree is
        built once while the same cloud (every byte) comes back (measured: 0.67 ms a configuration on a
        26 566-point sensor cloud where every point against every hull took 590 ms)."""
        pin = self.pin
        out = np.zeros((len(q), len(points)), dtype=bool)
        tree = self._tree(points) if len(points) > BALL_FROM else None
        for i, qi in enumerate(q):
            pin.forwardKinematics(self.model, self.data, qi)
            for a in self.checked:
                h, (c, r) = self.hulls[a], self.balls[a]
                M = self.data.oMi[h.body + 1]
                if tree is None:
                    local = (points - M.translation) @ M.rotation  # into the joint frame
                    out[i] |= h.contains(local, tol=0.0)
                    continue
                idx = np.asarray(tree.query_ball_point(M.rotation @ c + M.translation, r), dtype=np.int64)
                if idx.size:
                    local = (points[idx] - M.translation) @ M.rotation
                    out[i, idx] |= h.contains(local, tol=0.0)
        return out

    def _tree(self, points: np.ndarray) -> cKDTree:
        key = (points.shape, hashlib.blake2b(np.ascontiguousarray(points).tobytes(), digest_size=16).digest())
        if self._last_tree is None or self._last_tree[0] != key:
            self._last_tree = (key, cKDTree(points))
        return self._last_tree[1]

    def _scene_model(self, scene: Scene):
        """The robot's geometry with the scene's obstacles and the robot-obstacle pairs, built once while the
        same obstacles (every pose and size) come back: building it took ~0.4 ms, more than a check."""
        key = tuple(_fingerprint(o) for o in scene.obstacles)
        if self._last_scene is None or self._last_scene[0] != key:
            self._last_scene = (key, *self._build_scene_model(scene))
        return self._last_scene[1], self._last_scene[2]

    def _build_scene_model(self, scene: Scene):
        pin = self.pin
        gm = self.gm.copy()
        gm.removeAllCollisionPairs()
        for k, o in enumerate(scene.obstacles):
            M = pin.SE3(o.pose.rotation, o.pose.position)
            idx = gm.addGeometryObject(pin.GeometryObject(f"obstacle_{k}", 0, 0, M, _coal_shape(o)))
            for a in self.checked:
                gm.addCollisionPair(pin.CollisionPair(a, idx))
        return gm, gm.createData()

    def min_distance(self, q: np.ndarray, scene: Scene, stop_at_collision: bool = False) -> np.ndarray:
        pin = self.pin
        if not scene.obstacles:
            return np.full(len(q), np.inf)
        gm, gd = self._scene_model(scene)
        out = np.empty(len(q))
        for i, qi in enumerate(q):
            if stop_at_collision:
                hit = pin.computeCollisions(self.model, self.data, gm, gd, qi, True)
                out[i] = -1.0 if hit else 1.0
            else:
                pin.computeDistances(self.model, self.data, gm, gd, qi)
                out[i] = min(r.min_distance for r in gd.distanceResults)
        return out
