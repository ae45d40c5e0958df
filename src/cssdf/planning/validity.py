"""Is a state, or the straight motion between two states, valid? Two judges under one interface.

- ``FieldValidity``: the learned field at a margin (what our planners search with): a state is valid when
  it is inside the joint limits and ``phi(q) >= margin``, asked with the truncation just above the
  margin (docs/query.md, "Truncation"), so points farther than that cost only their bound. A motion
  takes a few field calls (``motion``): states ``COARSE`` apart certify their neighbourhoods where
  the field is ``>= margin + COARSE / 2`` (the true field is 1-Lipschitz in q), and only the rest is
  sampled at ``resolution`` (0.02 rad, twice the default margin: between two valid samples, where the
  field is right, ``phi >= margin - resolution / 2 >= 0``).
- ``ExactValidity``: the exact checker (limits, self-collision, the scene's primitives or the cloud
  against the robot's meshes), what the OMPL baselines search with and what decides solvability. A
  motion is free when the sphere-model certificate shows it (planning/verify.py ``certified_segments``)
  or when every state at ``resolution`` (0.01 rad) along it is.

Both answer ``states(q (M, dof)) -> (M,) bool`` and ``motion(a (dof,), b (dof,)) -> bool`` and count
what they were asked in ``calls``.
"""

from __future__ import annotations

import numpy as np

from ..field.rules.escape import Escape
from ..robots.motion import densify
from .verify import DEFAULT_RESOLUTION, certified_segments

FIELD_RESOLUTION = 0.02  # rad between the states a field motion check samples: twice the default margin
COARSE = 0.1  # rad: the first, certifying pass of a motion check
CAP_ABOVE = 1e-4  # rad: the truncation sits this far above the margin


class FieldValidity:
    def __init__(self, field, points: np.ndarray, margin: float, resolution: float = FIELD_RESOLUTION) -> None:
        self.field = field
        self.robot = field.robot
        self.points = np.ascontiguousarray(points, dtype=np.float32)
        self.margin = float(margin)
        self.resolution = float(resolution)
        self._lo = self.robot.lower.double().numpy()
        self._hi = self.robot.upper.double().numpy()
        self.calls = {"states": 0, "field_queries": 0}

    def clearance(self, q: np.ndarray, cap: float | None = None) -> np.ndarray:
        """``(M,)`` field values, truncated at ``cap`` (rad; answers above it are reported as ``cap``)."""
        self.calls["field_queries"] += 1
        self.calls["states"] += len(q)
        pts = self.points if len(self.points) else None
        saved = self.field.escape
        # A validity check only asks phi >= margin. Where a sphere holds a point the value is <= its
        # certified UB < 0 with or without the escape estimate (which refines the magnitude there, at
        # 30-100 us a pair), so the estimate is off for these calls.
        if saved.on:
            self.field.escape = Escape(0, saved.step)
        try:
            return np.asarray(
                self.field.query(np.asarray(q, np.float32), pts, grad=False, max_distance=cap).distance, np.float64
            )
        finally:
            self.field.escape = saved

    def clearance_and_gradient(self, q: np.ndarray, cap: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``(phi (M,), grad (M, dof))``, truncated at ``cap`` (gradient 0 there)."""
        self.calls["field_queries"] += 1
        self.calls["states"] += len(q)
        pts = self.points if len(self.points) else None
        r = self.field.query(np.asarray(q, np.float32), pts, grad=True, max_distance=cap)
        return np.asarray(r.distance, np.float64), np.asarray(r.gradient, np.float64)

    def states(self, q: np.ndarray) -> np.ndarray:
        q = np.atleast_2d(q)
        inside = np.all((q >= self._lo) & (q <= self._hi), axis=1)
        ok = inside.copy()
        if inside.any():
            ok[inside] = (
                self.clearance(q[inside], cap=self.margin + CAP_ABOVE) >= self.margin
            )  # a cap above: the float32 answer is never rounded below margin
        return ok

    def motion(self, a: np.ndarray, b: np.ndarray) -> bool:
        """Three field calls at most: states ``COARSE`` rad apart (every ``PROBE_STRIDE``-th first, the
        others if those are valid: ``_probe_order``), truncated at ``margin + COARSE / 2``; a
        state that reaches the truncation shows (1-Lipschitz) its neighbourhood out to the next coarse
        states valid. Only the coarse intervals next to a state below it are sampled at
        ``resolution`` in a second call, and any state below the margin ends the check."""
        coarse, _ = densify(np.stack([a, b]), max(COARSE, self.resolution))
        inside = np.all((coarse >= self._lo) & (coarse <= self._hi), axis=1)
        if not inside.all():
            return False
        cap = self.margin + 0.5 * COARSE
        d = np.empty(len(coarse))
        for part in _probe_order(len(coarse)):
            d[part] = self.clearance(coarse[part], cap=cap + CAP_ABOVE)
            if np.any(d[part] < self.margin):
                return False
        near = d < cap
        open_interval = near[:-1] | near[1:]  # interval k: coarse states k, k + 1
        if not open_interval.any():
            return True
        k = np.flatnonzero(open_interval)
        steps = max(2, int(np.ceil(COARSE / self.resolution)))
        t = np.arange(1, steps)[None, :, None] / steps
        fine = (coarse[k, None] + t * (coarse[k + 1, None] - coarse[k, None])).reshape(-1, coarse.shape[1])
        return bool(self.states(fine).all())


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


PROBE_STRIDE = 4  # coarse states: the first call of a long motion check asks every 4th (0.4 rad apart)
PROBE_FROM = 8  # coarse states: shorter motions are asked in one call


def _probe_order(n: int) -> list[np.ndarray]:
    """The coarse states of a motion check in one call or two: most of the motions a tree search asks
    for are invalid (84 % on planar2's problems) and an obstacle's region in C-space is rarely narrower
    than ``PROBE_STRIDE * COARSE``, so a first call on every ``PROBE_STRIDE``-th state ends most invalid
    checks at a quarter of the network rows; a valid motion pays one more call."""
    if n < PROBE_FROM:
        return [np.arange(n)]
    first = np.arange(PROBE_STRIDE // 2, n, PROBE_STRIDE)
    return [first, np.setdiff1d(np.arange(n), first)]
