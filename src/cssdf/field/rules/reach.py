"""Which points a truncated query can need: the cloud cut to what the spheres can reach (docs/query.md,
"Reach filter").

Under a truncation ``tau`` both engines skip every point whose per-sphere lower bound exceeds
``tau + margin`` (rules/culling.py, rules/composite.py), but they still pay a few passes over the whole
cloud per configuration to find that out (classes, link bounds, selection): ~1 ms per configuration at
1e4 points, the whole cost of a planner's edge check. The reach filter pays one pass per *group* of
nearby configurations instead and hands the engines only the points that can matter:

- a batch is cut into runs of consecutive configurations whose moving spheres stay within ``SPREAD`` m of
  the run's first configuration (a planner's edge, an MPC horizon: neighbours in joint space);
- a point is kept for a run when, for some moving sphere s, it lies within ``r_s + GAP_TOL + m_s +
  spread_s + SLACK`` of the sphere's centre at the run's first configuration (``spread_s``: how far that
  centre moves over the run; ``m_s = min(lip_s l, A_s l + G_s l^2 / 2)`` with ``l = tau + margin``,
  the smaller over the two speed-growth pairs, the farthest the sphere can move within ``l`` rad, ``A_s``
  its largest speed bound over the run: rules/culling.py). Every point the engines would not skip at
  some configuration of the run passes (triangle inequality), so no answer changes; a link's bounding
  ball is tested first, and only the points in the grid cells that ball touches are tested at all
  (rules/cloud_grid.py: the cloud's grid is built once and kept for the next calls on the same cloud);
- points colliding everywhere are always kept (their value does not depend on distance); points outside
  the workspace bounds are dropped and stand for themselves through one ``OUTSIDE`` sentinel per row:
  their value is the self term's, ``d_s``, and a row without a non-negative value would turn eq. 4 to
  its all-negative branch (the max) where the full cloud's skipped points keep it at the min.

The answer is the full cloud's, value and index (tests/field/rules/test_reach.py feeds both the same input);
the rows are padded to one length with sentinels so that one engine call serves the whole batch.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ...robots._fk_kernels import centre, fk_of
from ...robots.kinematic_arrays import KinematicArrays
from .composite import SELF
from .cloud_grid import CloudGrid, build_grid, cell_range
from .culling import link_centres_nb, speeds_nb
from .point_classes import EVERYWHERE, OUTSIDE, classify_nb

SPREAD = 0.05  # m: a run's spheres stay this close to where they were at its first configuration
SLACK = 1e-4  # m: float32 round-off between this test and the engines' own bounds
FILTER_FROM = 256  # points: below this a filter pass costs more than it saves
GRIDS_KEPT = 4  # clouds whose grids a filter keeps (rules/cloud_grid.py)


@njit(cache=True)
def _moving_centres(q, kin, moving):  # pragma: no cover
    """``(B, S_m, 3)`` float32 centres of the moving spheres and their speed bounds ``(B, S_m, 2)``, computed
    as the engines compute them."""
    B, J = q.shape
    R = np.empty((J, 3, 3), dtype=np.float32)
    t = np.empty((J, 3), dtype=np.float32)
    out = np.empty((B, moving.shape[0], 3), dtype=np.float32)
    speed = np.empty((B, moving.shape[0], 2), dtype=np.float32)
    for b in range(B):
        fk_of(q[b], kin, R, t)
        for k in range(moving.shape[0]):
            centre(R, t, kin.body, kin.local, moving[k], out[b, k])
        speeds_nb(out[b], moving, kin, R, t, speed[b])
    return out, speed


@njit(cache=True)
def _runs(cm, spread):  # pragma: no cover
    """Run starts ``(C + 1,)``: consecutive configurations whose spheres stay within ``spread`` of the run's first."""
    B, S = cm.shape[0], cm.shape[1]
    starts = np.empty(B + 1, dtype=np.int64)
    starts[0], n, b0 = 0, 1, 0
    for b in range(1, B):
        far = False
        for s in range(S):
            d2 = np.float32(0.0)
            for a in range(3):
                d2 += (cm[b, s, a] - cm[b0, s, a]) ** 2
            if d2 > spread * spread:
                far = True
                break
        if far:
            starts[n] = b
            n += 1
            b0 = b
    starts[n] = B
    return starts[: n + 1]


@njit(cache=True, inline="always")
def _run_reach(cm, speed, b0, b1, cull, limit, slack, reach, g_reach):  # pragma: no cover
    """For the run ``b0:b1``: each moving sphere's reach ``reach (S,)`` about its centre at ``b0`` and each
    link's ball ``g_reach (G,)`` about the link centre it returns ``(G, 3)``."""
    moving, group_of = cull.moving, cull.group_of
    G, S = cull.group_radius.shape[0], moving.shape[0]
    for s in range(S):
        moved, fast_f, fast_2 = np.float32(0.0), speed[b0, s, 0], speed[b0, s, 1]
        for b in range(b0 + 1, b1):
            d2 = np.float32(0.0)
            for a in range(3):
                d2 += (cm[b, s, a] - cm[b0, s, a]) ** 2
            moved = max(moved, np.sqrt(d2))
            fast_f, fast_2 = max(fast_f, speed[b, s, 0]), max(fast_2, speed[b, s, 1])
        half = limit * limit / 2
        motion = min(
            limit / cull.inv_lip[s],
            min(fast_f * limit + cull.growth[s, 0] * half, fast_2 * limit + cull.growth[s, 1] * half),
        )
        reach[s] = cull.radius[s] + cull.gap_tol + motion + moved + slack
    gc = link_centres_nb(cm[b0], group_of, G)
    g_reach[:] = 0.0
    for s in range(S):
        d2 = np.float32(0.0)
        for a in range(3):
            d2 += (cm[b0, s, a] - gc[group_of[s], a]) ** 2
        g_reach[group_of[s]] = max(g_reach[group_of[s]], np.sqrt(d2) + reach[s])
    return gc


@njit(cache=True, inline="always")
def _reaches(p, g, gc, g_reach, cm_b0, group_of, reach):  # pragma: no cover
    """Does point ``p`` lie in link ``g``'s ball and within reach of one of its spheres?"""
    dim = p.shape[0]
    d2 = np.float32(0.0)
    for a in range(dim):
        d2 += (p[a] - gc[g, a]) ** 2
    if d2 > g_reach[g] * g_reach[g]:
        return False
    for s in range(group_of.shape[0]):
        if group_of[s] != g:
            continue
        d2 = np.float32(0.0)
        for a in range(dim):
            d2 += (p[a] - cm_b0[s, a]) ** 2
        if d2 <= reach[s] * reach[s]:
            return True
    return False


@njit(cache=True)
def candidates_nb(q, pts, kin, cull, classes, limit, spread, slack):  # pragma: no cover
    """``q (B, J)``, ``pts (N, dim)`` float32, ``limit = tau + margin`` (rad) -> ``(starts (C + 1,), ptr
    (C + 1,), idx (M,))``: run c covers configurations ``starts[c]:starts[c + 1]`` and keeps the points
    ``idx[ptr[c]:ptr[c + 1]]`` (increasing). One pass over the whole cloud per run: the reference twin
    of ``candidates_grid_nb``, which gives the same arrays."""
    N = pts.shape[0]
    G, S = cull.group_radius.shape[0], cull.moving.shape[0]
    cls = np.empty(N, dtype=np.int8)
    classify_nb(pts, classes, cls)
    cm, speed = _moving_centres(q, kin, cull.moving)
    starts = _runs(cm, spread)
    C = starts.shape[0] - 1
    ptr = np.zeros(C + 1, dtype=np.int64)
    idx = np.empty(max(N, 16), dtype=np.int64)  # grown as runs add to it
    reach = np.empty(S, dtype=np.float32)
    g_reach = np.empty(G, dtype=np.float32)
    n = 0
    for c in range(C):
        b0 = starts[c]
        gc = _run_reach(cm, speed, b0, starts[c + 1], cull, limit, slack, reach, g_reach)
        for i in range(N):
            if cls[i] == OUTSIDE:
                continue
            keep = cls[i] == EVERYWHERE
            for g in range(G):
                if keep:
                    break
                keep = _reaches(pts[i], g, gc, g_reach, cm[b0], cull.group_of, reach)
            if keep:
                idx = _append(idx, n, i)
                n += 1
        ptr[c + 1] = n
    return starts, ptr, idx[:n]


@njit(cache=True)
def candidates_grid_nb(q, pts, kin, cull, limit, spread, slack, grid):  # pragma: no cover
    """``candidates_nb``'s arrays, visiting only the cells of the cloud's grid (rules/cloud_grid.py)
    that each link's ball can touch (``grid`` a ``CloudGrid`` of ``pts``)."""
    origin, inv_cell, dims, start, order = grid.origin, grid.inv_cell, grid.dims, grid.start, grid.order
    N = pts.shape[0]
    G, S = cull.group_radius.shape[0], cull.moving.shape[0]
    cm, speed = _moving_centres(q, kin, cull.moving)
    starts = _runs(cm, spread)
    C = starts.shape[0] - 1
    ptr = np.zeros(C + 1, dtype=np.int64)
    idx = np.empty(max(N, 16), dtype=np.int64)
    stamp = np.zeros(N, dtype=np.int64)  # c + 1: kept for run c
    reach = np.empty(S, dtype=np.float32)
    g_reach = np.empty(G, dtype=np.float32)
    lo, hi = np.empty(3, dtype=np.int64), np.empty(3, dtype=np.int64)
    n = 0
    for c in range(C):
        b0 = starts[c]
        gc = _run_reach(cm, speed, b0, starts[c + 1], cull, limit, slack, reach, g_reach)
        n0 = n
        for i in grid.always:
            stamp[i] = c + 1
            idx = _append(idx, n, i)
            n += 1
        for g in range(G):
            for a in range(3):
                lo[a], hi[a] = cell_range(gc[g, a], g_reach[g], origin, inv_cell, dims, a)
            for k0 in range(lo[0], hi[0] + 1):
                for k1 in range(lo[1], hi[1] + 1):
                    for k2 in range(lo[2], hi[2] + 1):
                        cell = (k0 * dims[1] + k1) * dims[2] + k2
                        for j in range(start[cell], start[cell + 1]):
                            i = order[j]
                            if stamp[i] == c + 1:
                                continue
                            if _reaches(pts[i], g, gc, g_reach, cm[b0], cull.group_of, reach):
                                stamp[i] = c + 1
                                idx = _append(idx, n, i)
                                n += 1
        idx[n0:n] = np.sort(idx[n0:n])
        ptr[c + 1] = n
    return starts, ptr, idx[:n]


@njit(cache=True, inline="always")
def _append(idx, n, i):  # pragma: no cover
    if n == idx.shape[0]:
        grown = np.empty(2 * n, dtype=np.int64)
        grown[:n] = idx[:n]
        idx = grown
    idx[n] = i
    return idx


class ReachFilter:
    """The filter for one field: ``select(q (B, dof), pts (N, dim), limit)`` -> ``Reached`` or None when
    nothing would be dropped."""

    def __init__(self, field) -> None:
        robot = field.robot
        self.kin = KinematicArrays.from_robot(robot, np.float32)
        self.culling = field.bounds.arrays()
        self.classes = field.point_classes.arrays()
        hi = self.classes.p_hi
        self.sentinel = (hi + np.float32(1.0)).astype(np.float32)  # beyond the workspace bounds: OUTSIDE
        self._grids: list[tuple[np.ndarray, CloudGrid]] = []  # (a copy of the cloud, its grid), newest last

    def grid(self, pts: np.ndarray) -> CloudGrid:
        """The grid of ``pts``: reused when one of the last ``GRIDS_KEPT`` clouds equals it by value (a
        compare of the whole array, ~1 % of a filter pass, and safe against a caller refilling its array;
        several are kept because a controller asks its union of clouds and each cloud in turn)."""
        for k, (cloud, grid) in enumerate(self._grids):
            if cloud.shape == pts.shape and np.array_equal(cloud, pts):
                self._grids.append(self._grids.pop(k))
                return grid
        grid = build_grid(pts, self.classes)
        self._grids = [*self._grids[-(GRIDS_KEPT - 1) :], (pts.copy(), grid)]
        return grid

    def select(self, q: np.ndarray, pts: np.ndarray, limit: float) -> "Reached | None":
        starts, ptr, idx = candidates_grid_nb(
            q, pts, self.kin, self.culling, np.float32(limit), np.float32(SPREAD), np.float32(SLACK), self.grid(pts)
        )
        counts = np.diff(ptr)
        if counts.max(initial=0) >= pts.shape[0]:
            return None
        per_run = np.repeat(np.arange(len(counts)), np.diff(starts))  # run of each configuration
        width = int(counts.max(initial=0)) + 1  # at least one sentinel per row
        index = np.full((len(counts), width), -1, dtype=np.int64)
        col = np.arange(len(idx)) - np.repeat(ptr[:-1], counts)
        index[np.repeat(np.arange(len(counts)), counts), col] = idx
        rows = np.where(index[..., None] >= 0, pts[np.maximum(index, 0)], self.sentinel[None, None, :])
        return Reached(np.ascontiguousarray(rows[per_run], dtype=np.float32), index[per_run], int(len(counts)))


class Reached:
    """``points (B, M, dim)``: each configuration's kept points (sentinels pad the rows), ``index (B,
    M)``: their indices in the cloud (-1: a sentinel), ``runs``: how many runs the batch was cut into."""

    def __init__(self, points: np.ndarray, index: np.ndarray, runs: int) -> None:
        self.points, self.index, self.runs = points, index, runs

    def cloud_index(self, idx: np.ndarray) -> np.ndarray:
        """An engine's answer index ``(B,)`` (into the rows) -> the cloud's (SELF / FAR kept; a sentinel,
        whose value is the self term's, reads as SELF)."""
        out = idx.copy()
        hit = np.flatnonzero(idx >= 0)
        out[hit] = self.index[hit, idx[hit]]
        out[out == -1] = SELF  # a sentinel (never expected: its value is d_s, and a tie with d_s reads SELF)
        return out
