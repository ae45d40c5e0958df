"""The two judges the planners use beside the compiled sphere-model checks (planning/sphere_checks.py).

- ``FieldValidity``: the learned field's values and gradients, truncated (docs/query.md, "Truncation"):
  what the optimiser's safety penalty asks (``clearance_and_gradient``).
- ``ExactValidity``: the exact checker (limits, self-collision, the scene's primitives or the cloud
  against the robot's meshes), what the OMPL baselines search with and what decides solvability. A
  motion is free when the sphere-model certificate shows it (planning/verify.py ``certified_segments``)
  or when every state at ``resolution`` (0.01 rad) along it is. It answers ``states(q (M, dof)) -> (M,)
  bool`` and ``motion(a (dof,), b (dof,)) -> bool`` and counts what it was asked in ``calls``.
"""

from __future__ import annotations

import numpy as np

from ..robots.motion import densify
from .verify import DEFAULT_RESOLUTION, certified_segments


class FieldValidity:
    def __init__(self, field, points: np.ndarray) -> None:
        self.field = field
        self.points = np.ascontiguousarray(points, dtype=np.float32)
        self.calls = {"states": 0, "field_queries": 0}

    def clearance_and_gradient(self, q: np.ndarray, cap: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``(phi (M,), grad (M, dof))``, truncated at ``cap`` (gradient 0 there)."""
        self.calls["field_queries"] += 1
        self.calls["states"] += len(q)
        pts = self.points if len(self.points) else None
        r = self.field.query(np.asarray(q, np.float32), pts, grad=True, max_distance=cap)
        return np.asarray(r.distance, np.float64), np.asarray(r.gradient, np.float64)


class ExactValidity:
    def __init__(
        self, checker, scene=None, points: np.ndarray | None = None, resolution: float = DEFAULT_RESOLUTION
    ) -> None:
        self.checker = checker
        self.robot = checker.robot
        self.scene = scene
        self.points = None if points is None or not len(points) else np.asarray(points, np.float64)
        self.resolution = float(resolution)
        self._lo = self.robot.lower.double().numpy()
        self._hi = self.robot.upper.double().numpy()
        self.calls = {"states": 0, "certified": 0}

    def states(self, q: np.ndarray) -> np.ndarray:
        q = np.atleast_2d(np.asarray(q, np.float64))
        self.calls["states"] += len(q)
        ok = np.all((q >= self._lo) & (q <= self._hi), axis=1)
        if ok.any():
            idx = np.flatnonzero(ok)
            ok[idx] = ~np.asarray(self.checker.self_collision(q[idx]))
        if ok.any() and (self.scene is not None or self.points is not None):
            idx = np.flatnonzero(ok)
            if self.scene is not None:
                hit = np.asarray(self.checker.scene_collision(q[idx], self.scene))
            else:
                hit = np.asarray(self.checker.points_collision(q[idx], self.points))
            ok[idx] = ~hit
        return ok

    def motion(self, a: np.ndarray, b: np.ndarray) -> bool:
        w = np.stack([a, b]).astype(np.float64)
        if certified_segments(
            self.robot, w, scene=self.scene, points=self.points, fixed_links=self.checker.fixed_links
        )[0]:
            self.calls["certified"] += 1
            return True
        states, _ = densify(w, self.resolution)
        return bool(self.states(states[1:]).all())
