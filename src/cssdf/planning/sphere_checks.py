"""Compiled state and motion checks on the conservative sphere model: what the planners search with and
what ``verify_path`` certifies with, with no network and no pass over the whole cloud.

The obstacles are a cloud (through its ``CloudProximity``, geometry/proximity.py) and/or a scene's
primitives (boxes, spheres, cylinders; 2-D circles and rectangles), each with its exact distance. For a
configuration q, sphere s's *gap* is its clearance to the nearest obstacle minus ``PROTRUSION`` (how far
the collision hulls may reach beyond the spheres: planning/verify.py), and a checked pair's gap is the
distance of the centres minus both radii and ``2 PROTRUSION``.

- **State** at ``margin`` (m): inside the joint limits, every moving sphere's gap and every checked pair's
  gap ``>= margin``. The obstacle test stops at the first sphere that fails.
- **Motion** ``a -> b`` (straight in joint space, length L, unit direction e), by conservative advancement:
  at a state whose gaps are all ``>= margin``, sphere s cannot touch its nearest obstacle within ``gap_s /
  lip_s`` rad (its centre moves at most ``lip_s`` m per rad: groundtruth/bounds.py), nor within the root
  d of ``v_s d + G_s d^2 / 2 = gap_s``, where ``v_s = |J_s(q) e|`` is its speed along the motion now and
  ``G_s`` bounds how fast that speed can change (``_growth``); the larger of the two holds. Pair k the
  same with the two spheres' relative speed, ``G_i + G_j`` and ``pair_lip_k``. The next state is that far
  along the segment. Every point of the segment is then within a free stretch of a checked state: the
  whole motion is free on the sphere model (not sampled), and the visited states keep the margin. The
  number of states is at most ``L max(lip) / margin`` + 1. A search's motion checks first try ``PROBES``
  states in bisection order (at the margin too): most motions a search asks for are invalid.
- **Certificate** (``segments_free``): the same advancement with margin 0 (gaps strictly positive), for
  the verification of any path; a segment that needs more than ``MAX_STEPS`` states is left to the exact
  checker.

The gaps are asked with ``need = STEP_NEED`` above the margin (proximity.py: exact below it, a lower
bound above), so free space is crossed in steps of about ``STEP_NEED / lip`` rad.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit, prange

from ..geometry.proximity import FAR, CloudProximity, GridArrays, sphere_clearance
from ..groundtruth.bounds import kinematic_bounds
from ..robots._fk_kernels import fk
from ..robots.kinematic_arrays import KinematicArrays
from ..scenes.primitives import Box, Circle, Cylinder, Rectangle, Sphere
from .verify import PROTRUSION

STEP_NEED = 0.01  # m above the margin that a motion check's gaps are exact to; above it the map's bound (module doc)
SERIAL_BELOW = 32  # states: smaller batches are checked on one thread (no thread start-up)
PROBES = 7  # states a motion check tries first (bisection order) before the advancement
MAX_STEPS = 4000  # states a certificate may visit on one segment before it leaves it to the exact checker
_BOX, _BALL, _CYL = 0, 1, 2
_FLAT = 1e6  # m: the half height of a 2-D primitive's prism (the 2-D robots' spheres sit at z = 0)


class ModelArrays(NamedTuple):
    """``lip (S,)`` m/rad; ``checked (S,)`` bool: spheres tested against obstacles (those a joint moves);
    ``pairs (P, 2)`` int64, ``pair_lip (P,)``; ``lower`` / ``upper (dof,)`` the joint limits; ``rho (S, J)``
    the bound on each Jacobian column's length (groundtruth/bounds.py)."""

    lip: np.ndarray
    checked: np.ndarray
    pairs: np.ndarray
    pair_lip: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    rho: np.ndarray


class PrimitiveArrays(NamedTuple):
    """A scene's primitives: ``kind (M,)`` (0 box, 1 ball, 2 cylinder), ``rot (M, 3, 3)`` / ``pos (M, 3)``
    the pose (``x_base = rot x_local + pos``), ``size (M, 3)`` half extents (box), radius (ball),
    radius and half height (cylinder); ``n`` how many."""

    kind: np.ndarray
    rot: np.ndarray
    pos: np.ndarray
    size: np.ndarray
    n: int


def primitive_arrays(scene) -> PrimitiveArrays:
    """The packed primitives of a ``Scene`` (or of None: none)."""
    rows = []
    for o in () if scene is None else scene.obstacles:
        if isinstance(o, Box):
            rows.append((_BOX, o.pose.rotation, o.pose.position, np.asarray(o.size, float) / 2))
        elif isinstance(o, Sphere):
            rows.append((_BALL, np.eye(3), o.pose.position, (o.radius, 0.0, 0.0)))
        elif isinstance(o, Cylinder):
            rows.append((_CYL, o.pose.rotation, o.pose.position, (o.radius, o.height / 2, 0.0)))
        elif isinstance(o, Circle):
            rows.append((_BALL, np.eye(3), (*o.center, 0.0), (o.radius, 0.0, 0.0)))
        elif isinstance(o, Rectangle):
            c, s = math.cos(o.angle), math.sin(o.angle)
            rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
            rows.append((_BOX, rot, (*o.center, 0.0), (o.size[0] / 2, o.size[1] / 2, _FLAT)))
        else:  # pragma: no cover - Scene admits only these
            raise TypeError(f"unknown primitive {type(o).__name__}")
    if not rows:
        return PrimitiveArrays(np.zeros(1, np.int64), np.eye(3)[None], np.zeros((1, 3)), np.zeros((1, 3)), 0)
    return PrimitiveArrays(
        np.array([r[0] for r in rows], np.int64),
        np.ascontiguousarray(np.stack([np.asarray(r[1], float) for r in rows])),
        np.ascontiguousarray(np.stack([np.asarray(r[2], float) for r in rows])),
        np.ascontiguousarray(np.stack([np.asarray(r[3], float) for r in rows])),
        len(rows),
    )


@njit(cache=True, inline="always")
def _primitive_distance(kind, rot, pos, size, m, x0, x1, x2):  # pragma: no cover
    """Signed distance of a point to primitive m (the Scene's formulas, scenes/primitives.py)."""
    d0, d1, d2 = x0 - pos[m, 0], x1 - pos[m, 1], x2 - pos[m, 2]
    if kind[m] == _BALL:
        return math.sqrt(d0 * d0 + d1 * d1 + d2 * d2) - size[m, 0]
    l0 = rot[m, 0, 0] * d0 + rot[m, 1, 0] * d1 + rot[m, 2, 0] * d2
    l1 = rot[m, 0, 1] * d0 + rot[m, 1, 1] * d1 + rot[m, 2, 1] * d2
    l2 = rot[m, 0, 2] * d0 + rot[m, 1, 2] * d1 + rot[m, 2, 2] * d2
    if kind[m] == _BOX:
        q0, q1, q2 = abs(l0) - size[m, 0], abs(l1) - size[m, 1], abs(l2) - size[m, 2]
        o = math.sqrt(max(q0, 0.0) ** 2 + max(q1, 0.0) ** 2 + max(q2, 0.0) ** 2)
        return o + min(max(q0, q1, q2), 0.0)
    q0, q1 = math.sqrt(l0 * l0 + l1 * l1) - size[m, 0], abs(l2) - size[m, 1]
    return math.sqrt(max(q0, 0.0) ** 2 + max(q1, 0.0) ** 2) + min(max(q0, q1), 0.0)


@njit(cache=True, inline="always")
def _state_gaps(q, kin, model, grid, prims, margin, need, R, t, cen, gap, pgap):  # pragma: no cover
    """Fill ``cen (S, 3)``, ``gap (S,)`` and ``pgap (P,)`` at q; returns False at the first gap below
    ``margin`` (or a joint outside its limits), the rest then unfilled. The NamedTuples' arrays are read
    into locals once: passed whole to an inlined helper they cost reference counts at every call."""
    lower, upper = model.lower, model.upper
    for j in range(q.shape[0]):
        if not (lower[j] <= q[j] <= upper[j]):  # NaN fails too
            return False
    fk(q, kin.parent, kin.revolute, kin.P_R, kin.P_t, kin.P_K, kin.P_K2, kin.axis, R, t)
    body, local, radius, checked = kin.body, kin.local, kin.radius, model.checked
    S = radius.shape[0]
    for s in range(S):  # the centres (robots/_fk_kernels.py centre, without a view per sphere)
        b = body[s]
        for a in range(3):
            if b < 0:
                cen[s, a] = local[s, a]
            else:
                cen[s, a] = R[b, a, 0] * local[s, 0] + R[b, a, 1] * local[s, 1] + R[b, a, 2] * local[s, 2] + t[b, a]
    origin, cell, dims, start, srt, dmap = grid.origin, grid.cell, grid.dims, grid.start, grid.sorted, grid.dmap
    n = grid.n
    kind, rot, pos, size, n_prims = prims.kind, prims.rot, prims.pos, prims.size, prims.n
    wide = need + PROTRUSION
    # three tight passes (the cloud, the primitives, the margin): one loop doing all three compiled to
    # code 1.5 us a state slower (measured, Panda)
    for s in range(S):
        cl = sphere_clearance(origin, cell, dims, start, srt, dmap, n, cen[s, 0], cen[s, 1], cen[s, 2], radius[s], wide)
        gap[s] = max(need, cl - PROTRUSION) if cl >= wide else cl - PROTRUSION  # need exactly: no rounding below
    if n_prims > 0:
        for s in range(S):
            for m in range(n_prims):
                d = _primitive_distance(kind, rot, pos, size, m, cen[s, 0], cen[s, 1], cen[s, 2])
                gap[s] = min(gap[s], d - radius[s] - PROTRUSION)
    for s in range(S):
        if not checked[s]:
            gap[s] = FAR
        elif gap[s] < margin:
            return False
    pairs = model.pairs
    for k in range(pairs.shape[0]):
        i, j = pairs[k, 0], pairs[k, 1]
        d = math.sqrt((cen[i, 0] - cen[j, 0]) ** 2 + (cen[i, 1] - cen[j, 1]) ** 2 + (cen[i, 2] - cen[j, 2]) ** 2)
        pgap[k] = d - radius[i] - radius[j] - 2 * PROTRUSION
        if pgap[k] < margin:
            return False
    return True


class StateGaps(NamedTuple):
    """One state's gaps (``SphereChecks.gaps``): ``centres (S, 3)`` of every sphere, ``gap (S,)`` each
    checked sphere's clearance minus ``PROTRUSION`` (``FAR`` for the unchecked ones), ``pair_gap (P,)`` each
    checked pair's distance minus both radii and ``2 PROTRUSION`` (m)."""

    centres: np.ndarray
    gap: np.ndarray
    pair_gap: np.ndarray


class Work(NamedTuple):
    """Scratch arrays of one thread: frames ``R (J, 3, 3)``, ``t (J, 3)``, centres ``cen (S, 3)``, gaps
    ``gap (S,)``, pair gaps ``pgap (P,)``, a configuration ``q (dof,)``; for a motion's direction, the
    bodies' angular and linear terms ``W``, ``U (J, 3)``, the spheres' speeds ``v (S,)`` and growth
    ``G (S,)``."""

    R: np.ndarray
    t: np.ndarray
    cen: np.ndarray
    gap: np.ndarray
    pgap: np.ndarray
    q: np.ndarray
    W: np.ndarray
    U: np.ndarray
    v: np.ndarray
    G: np.ndarray


@njit(cache=True)
def new_work(kin, model):  # pragma: no cover
    J = kin.parent.shape[0]
    S = kin.radius.shape[0]
    return Work(
        np.empty((J, 3, 3)),
        np.empty((J, 3)),
        np.empty((S, 3)),
        np.empty(S),
        np.empty(max(model.pairs.shape[0], 1)),
        np.empty(J),
        np.empty((J, 3)),
        np.empty((J, 3)),
        np.empty(S),
        np.empty(S),
    )


@njit(cache=True)
def state_ok(q, kin, model, grid, prims, margin, w):  # pragma: no cover
    return _state_gaps(q, kin, model, grid, prims, margin, margin, w.R, w.t, w.cen, w.gap, w.pgap)


@njit(cache=True)
def _growth(e, kin, model, w):  # pragma: no cover
    """``w.G[s]``: how fast sphere s's speed along the unit direction ``e`` can change per rad of the
    straight motion: ``sum_{j,k} |e_j| |e_k| rho[s, down(j, k)]`` (each derivative of a Jacobian column
    along the chain is a cross product with a unit axis of the downstream column: at most its length)."""
    J = e.shape[0]
    anc = kin.ancestors
    rho = model.rho
    for s in range(kin.radius.shape[0]):
        g = 0.0
        for j in range(J):
            if rho[s, j] == 0.0 or e[j] == 0.0:
                continue
            for k in range(J):
                if rho[s, k] == 0.0:
                    continue
                down = j if anc[j, k] else k  # anc[j, k]: joint k moves joint j's body
                g += abs(e[j]) * abs(e[k]) * rho[s, down]
        w.G[s] = g
    return 0


@njit(cache=True)
def _free_step(e, kin, model, w):  # pragma: no cover
    """The joint motion (rad) along the unit direction ``e`` that no sphere or pair can close from the
    state in ``w``: per sphere the larger of ``gap / lip`` and the root of ``v d + G d^2 / 2 = gap`` (``v``
    its speed along e now: the bodies' velocity terms ``W x c - U`` summed down the chain)."""
    J = e.shape[0]
    R, t, axis, revolute, parent = w.R, w.t, kin.axis, kin.revolute, kin.parent
    W, U = w.W, w.U
    for i in range(J):
        a0 = R[i, 0, 0] * axis[i, 0] + R[i, 0, 1] * axis[i, 1] + R[i, 0, 2] * axis[i, 2]
        a1 = R[i, 1, 0] * axis[i, 0] + R[i, 1, 1] * axis[i, 1] + R[i, 1, 2] * axis[i, 2]
        a2 = R[i, 2, 0] * axis[i, 0] + R[i, 2, 1] * axis[i, 1] + R[i, 2, 2] * axis[i, 2]
        p = parent[i]
        for a in range(3):
            W[i, a] = W[p, a] if p >= 0 else 0.0
            U[i, a] = U[p, a] if p >= 0 else 0.0
        if revolute[i]:  # e_i a_i x (c - o_i) = (e_i a_i) x c - e_i (a_i x o_i)
            W[i, 0] += e[i] * a0
            W[i, 1] += e[i] * a1
            W[i, 2] += e[i] * a2
            U[i, 0] += e[i] * (a1 * t[i, 2] - a2 * t[i, 1])
            U[i, 1] += e[i] * (a2 * t[i, 0] - a0 * t[i, 2])
            U[i, 2] += e[i] * (a0 * t[i, 1] - a1 * t[i, 0])
        else:
            U[i, 0] -= e[i] * a0
            U[i, 1] -= e[i] * a1
            U[i, 2] -= e[i] * a2
    body, cen, v = kin.body, w.cen, w.v
    vel = np.empty((kin.radius.shape[0], 3))
    for s in range(kin.radius.shape[0]):
        b = body[s]
        if b < 0:
            v[s] = 0.0
            vel[s, 0] = vel[s, 1] = vel[s, 2] = 0.0
            continue
        x0 = W[b, 1] * cen[s, 2] - W[b, 2] * cen[s, 1] - U[b, 0]
        x1 = W[b, 2] * cen[s, 0] - W[b, 0] * cen[s, 2] - U[b, 1]
        x2 = W[b, 0] * cen[s, 1] - W[b, 1] * cen[s, 0] - U[b, 2]
        vel[s, 0], vel[s, 1], vel[s, 2] = x0, x1, x2
        v[s] = math.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
    step = 1e30
    for s in range(kin.radius.shape[0]):
        if model.checked[s]:
            step = min(step, _reach(w.gap[s], v[s], w.G[s], model.lip[s]))
    pairs = model.pairs
    for k in range(pairs.shape[0]):
        i, j = pairs[k, 0], pairs[k, 1]
        rel = math.sqrt((vel[i, 0] - vel[j, 0]) ** 2 + (vel[i, 1] - vel[j, 1]) ** 2 + (vel[i, 2] - vel[j, 2]) ** 2)
        step = min(step, _reach(w.pgap[k], rel, w.G[i] + w.G[j], model.pair_lip[k]))
    return step


@njit(cache=True, inline="always")
def _reach(gap, v, G, lip):  # pragma: no cover
    """The joint motion within which a gap closing at speed at most ``v + G d`` (and at most ``lip``)
    stays open: the larger of the two bounds' answers (the root of ``v d + G d^2 / 2 = gap`` in the form
    ``2 gap / (v + sqrt(v^2 + 2 G gap))``, exact as G -> 0)."""
    if gap <= 0.0:
        return 0.0
    den = v + math.sqrt(v * v + 2.0 * G * gap)
    return max(gap / lip, 2.0 * gap / den) if den > 0.0 else 1e30


@njit(cache=True)
def motion_ok(a, b, kin, model, grid, prims, margin, max_steps, w, probes=0):  # pragma: no cover
    """The straight motion a -> b is free on the sphere model, every visited state at ``margin`` (module
    doc); also False after ``max_steps`` states. ``probes``: states tried first in bisection order (the
    search's motions: ``PROBES``; a certificate of a verified path's short segments: none)."""
    dof = a.shape[0]
    L = 0.0
    for j in range(dof):
        L += (b[j] - a[j]) ** 2
    L = math.sqrt(L)
    e = np.zeros(dof)
    if L > 0.0:
        for j in range(dof):
            e[j] = (b[j] - a[j]) / L
    # most motions a search asks for are invalid: a few states in bisection order first (1/2, 1/4, 3/4,
    # 1/8, ...) end most of those at a handful of state checks instead of an advancement up to the obstacle
    for k in range(probes):
        level = 1 << int(math.log2(k + 1))  # 1, 2, 2, 4, 4, 4, 4
        u = (2 * (k + 1 - level) + 1) / (2 * level)
        for j in range(dof):
            w.q[j] = a[j] + u * (b[j] - a[j])
        if not _state_gaps(w.q, kin, model, grid, prims, margin, margin, w.R, w.t, w.cen, w.gap, w.pgap):
            return False
    _growth(e, kin, model, w)
    u = 0.0
    for _ in range(max_steps):
        for j in range(dof):
            w.q[j] = a[j] + u * (b[j] - a[j])
        if not _state_gaps(w.q, kin, model, grid, prims, margin, margin + STEP_NEED, w.R, w.t, w.cen, w.gap, w.pgap):
            return False
        if u >= 1.0:
            return True
        step = _free_step(e, kin, model, w)
        if margin <= 0.0 and step <= 1e-9:
            return False
        u = 1.0 if L <= 0.0 else min(1.0, u + step / L)
    return False


@njit(parallel=True, cache=True)
def _segments_nb(w_path, kin, model, grid, prims, max_steps, out):  # pragma: no cover
    for k in prange(w_path.shape[0] - 1):
        w = new_work(kin, model)
        out[k] = motion_ok(w_path[k], w_path[k + 1], kin, model, grid, prims, 0.0, max_steps, w)


@njit(parallel=True, cache=True)
def _states_nb(qs, kin, model, grid, prims, margin, out):  # pragma: no cover
    for b in prange(qs.shape[0]):
        w = new_work(kin, model)
        out[b] = state_ok(qs[b], kin, model, grid, prims, margin, w)


@njit(cache=True)
def _states_serial(qs, kin, model, grid, prims, margin, out):  # pragma: no cover
    """``_states_nb`` for a few states: no thread start-up (measured: ~15 us a call)."""
    w = new_work(kin, model)
    for b in range(qs.shape[0]):
        out[b] = state_ok(qs[b], kin, model, grid, prims, margin, w)


@njit(parallel=True, cache=True)
def _bounds_nb(qs, kin, model, grid, prims, cap, out):  # pragma: no cover
    for b in prange(qs.shape[0]):
        w = new_work(kin, model)
        if not _state_gaps(qs[b], kin, model, grid, prims, -1e30, cap, w.R, w.t, w.cen, w.gap, w.pgap):
            out[b] = 0.0  # outside the joint limits: not bounded here
            continue
        lb = 1e30
        for s in range(kin.radius.shape[0]):
            if model.checked[s]:
                lb = min(lb, (w.gap[s] + PROTRUSION) / model.lip[s])
        out[b] = lb


class SphereChecks:
    """The compiled checks of one robot against one set of obstacles: ``points (N, dim)`` (a cloud, or a
    ``CloudProximity`` already built for it) and/or ``scene`` (its primitives). ``fixed_links=False``
    leaves the spheres no joint moves (the mount) out of the obstacle test, as the exact checker does."""

    def __init__(self, robot, points=None, scene=None, fixed_links: bool = False) -> None:
        self.robot = robot
        self.fixed_links = bool(fixed_links)
        self.kin = _kinematic(robot)
        self.model = _model(robot, fixed_links)
        if isinstance(points, CloudProximity):
            self.proximity = points
        else:
            self.proximity = CloudProximity(np.zeros((0, 3)) if points is None else points)
        self.grid: GridArrays = self.proximity.grid
        self.prims = primitive_arrays(scene)
        self._work = new_work(self.kin, self.model)

    def states(self, q, margin: float = 0.0) -> np.ndarray:
        """``q (M, dof)`` -> ``(M,)`` bool: valid at ``margin`` (m; module doc)."""
        q = np.ascontiguousarray(np.atleast_2d(q), np.float64)
        out = np.empty(len(q), dtype=np.bool_)
        kernel = _states_serial if len(q) < SERIAL_BELOW else _states_nb
        kernel(q, self.kin, self.model, self.grid, self.prims, float(margin), out)
        return out

    def motion(self, a, b, margin: float = 0.0, max_steps: int = MAX_STEPS) -> bool:
        """The straight motion ``a -> b`` ``(dof,)`` is free, its visited states at ``margin`` (m)."""
        return bool(
            motion_ok(
                np.ascontiguousarray(a, np.float64),
                np.ascontiguousarray(b, np.float64),
                self.kin,
                self.model,
                self.grid,
                self.prims,
                float(margin),
                int(max_steps),
                self._work,
                PROBES,
            )
        )

    def segments_free(self, waypoints, max_steps: int = MAX_STEPS) -> np.ndarray:
        """``waypoints (K, dof)`` -> ``(K - 1,)`` bool: segment k is free along its whole length on the
        sphere model (the certificate of the module doc)."""
        w = np.ascontiguousarray(waypoints, np.float64)
        out = np.zeros(max(len(w) - 1, 0), dtype=np.bool_)
        if len(w) > 1:
            _segments_nb(w, self.kin, self.model, self.grid, self.prims, int(max_steps), out)
        return out

    def gaps(self, q, need: float) -> StateGaps | None:
        """``q (dof,)`` -> ``StateGaps`` at q, exact below ``need`` (m; a lower bound above), or None where q
        is outside the joint limits (no gap is computed there). One state, on this thread (~15 us on the
        Panda against a cloud)."""
        w = self._work
        q = np.ascontiguousarray(q, np.float64)
        if not _state_gaps(q, self.kin, self.model, self.grid, self.prims, -1e30, float(need), w.R, w.t, w.cen,
                           w.gap, w.pgap):  # fmt: skip
            return None
        return StateGaps(w.cen.copy(), w.gap.copy(), w.pgap[: len(self.model.pairs)].copy())

    def distance_bounds(self, q, cap: float) -> np.ndarray:
        """``q (M, dof)`` -> ``(M,)``: a lower bound (rad) on the joint motion that brings any moving sphere
        into contact with an obstacle, ``min_s clearance_s / lip_s``, exact in the clearances below ``cap``
        (m) -- the field's obstacle term is at least this on the sphere model."""
        q = np.ascontiguousarray(np.atleast_2d(q), np.float64)
        out = np.empty(len(q))
        _bounds_nb(q, self.kin, self.model, self.grid, self.prims, float(cap), out)
        return out


_CACHE: dict = {}  # (what, id(robot), ...) -> (robot, arrays): the robot held, so its id is not reused


def _kinematic(robot) -> KinematicArrays:
    key = ("kin", id(robot))
    if key not in _CACHE:
        _CACHE[key] = (robot, KinematicArrays.from_robot(robot, np.float64))
    return _CACHE[key][1]


def _model(robot, fixed_links: bool) -> ModelArrays:
    key = ("model", id(robot), bool(fixed_links))
    if key not in _CACHE:
        kb = kinematic_bounds(robot)
        checked = (robot.sphere_body.numpy() >= 0) if not fixed_links else np.ones(robot.num_spheres, bool)
        arrays = ModelArrays(
            lip=np.ascontiguousarray(kb.lip, np.float64),
            checked=np.ascontiguousarray(checked, np.bool_),
            pairs=np.ascontiguousarray(robot.self_collision_pairs.numpy().reshape(-1, 2), np.int64),
            pair_lip=np.ascontiguousarray(kb.pair_lip, np.float64),
            lower=robot.lower.double().numpy().copy(),
            upper=robot.upper.double().numpy().copy(),
            rho=np.ascontiguousarray(kb.rho, np.float64),
        )
        _CACHE[key] = (robot, arrays)
    return _CACHE[key][1]
