"""Which points a truncated query can need: the cloud cut to what the spheres can reach (docs/query.md,
"Reach filter").

Under a truncation ``tau`` both engines skip every point whose per-sphere lower bound exceeds
``tau + margin`` (rules/culling.py, rules/composite.py), but they still pay a few passes over the whole
cloud per configuration to find that out (classes, link bounds, selection): ~1 ms per configuration at
1e4 points, the whole cost of a planner's edge check. The reach filter pays one pass per *group* of
nearby configurations instead and hands the engines only the points that can matter:

- a batch is cut into runs of consecutive configurations whose moving spheres stay within ``SPREAD`` m of
  the run's first configuration (a planner's edge, an MPC horizon: neighbours in joint space);
- a point is kept for a run when, for some moving sphere s, it lies within ``r_s + GAP_TOL +
  lip_s (tau + margin) + spread_s + SLACK`` of the sphere's centre at the run's first configuration
  (``spread_s``: how far that centre moves over the run). Every point the engines would not skip at
  some configuration of the run passes (triangle inequality), so no answer changes; a link's bounding
  ball is tested first, so most points cost one distance per link;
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
from .composite import SELF
from .culling import link_centres_nb
from .point_classes import EVERYWHERE, OUTSIDE, classify_nb

SPREAD = 0.05  # m: a run's spheres stay this close to where they were at its first configuration
SLACK = 1e-4  # m: float32 round-off between this test and the engines' own bounds
FILTER_FROM = 256  # points: below this a filter pass costs more than it saves


@njit(cache=True)
def _moving_centres(q, kin, moving):  # pragma: no cover
    """``(B, S_m, 3)`` float32 centres of the moving spheres."""
    B, J = q.shape
    R = np.empty((J, 3, 3), dtype=np.float32)
    t = np.empty((J, 3), dtype=np.float32)
    out = np.empty((B, moving.shape[0], 3), dtype=np.float32)
    for b in range(B):
        fk_of(q[b], kin, R, t)
        for k in range(moving.shape[0]):
            centre(R, t, kin.body, kin.local, moving[k], out[b, k])
    return out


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


@njit(cache=True)
def candidates_nb(q, pts, kin, cull, classes, limit, spread, slack):  # pragma: no cover
    """``q (B, J)``, ``pts (N, dim)`` float32, ``limit = tau + margin`` (rad) -> ``(starts (C + 1,), ptr
    (C + 1,), idx (M,))``: run c covers configurations ``starts[c]:starts[c + 1]`` and keeps the points
    ``idx[ptr[c]:ptr[c + 1]]`` (increasing)."""
    N, dim = pts.shape[0], pts.shape[1]
    moving, group_of = cull.moving, cull.group_of
    G, S = cull.group_radius.shape[0], moving.shape[0]
    cls = np.empty(N, dtype=np.int8)
    classify_nb(pts, classes, cls)
    cm = _moving_centres(q, kin, moving)
    starts = _runs(cm, spread)
    C = starts.shape[0] - 1
    ptr = np.zeros(C + 1, dtype=np.int64)
    idx = np.empty(max(N, 16), dtype=np.int64)  # grown as runs add to it
    reach = np.empty(S, dtype=np.float32)
    g_reach = np.empty(G, dtype=np.float32)
    n = 0
    for c in range(C):
        b0, b1 = starts[c], starts[c + 1]
        for s in range(S):
            moved = np.float32(0.0)
            for b in range(b0 + 1, b1):
                d2 = np.float32(0.0)
                for a in range(3):
                    d2 += (cm[b, s, a] - cm[b0, s, a]) ** 2
                moved = max(moved, np.sqrt(d2))
            reach[s] = cull.radius[s] + cull.gap_tol + limit / cull.inv_lip[s] + moved + slack
        gc = link_centres_nb(cm[b0], group_of, G)
        g_reach[:] = 0.0
        for s in range(S):
            d2 = np.float32(0.0)
            for a in range(3):
                d2 += (cm[b0, s, a] - gc[group_of[s], a]) ** 2
            g_reach[group_of[s]] = max(g_reach[group_of[s]], np.sqrt(d2) + reach[s])
        for i in range(N):
            if cls[i] == OUTSIDE:
                continue
            keep = cls[i] == EVERYWHERE
            for g in range(G):
                if keep:
                    break
                d2 = np.float32(0.0)
                for a in range(dim):
                    d2 += (pts[i, a] - gc[g, a]) ** 2
                if d2 > g_reach[g] * g_reach[g]:
                    continue
                for s in range(S):
                    if group_of[s] != g:
                        continue
                    d2 = np.float32(0.0)
                    for a in range(dim):
                        d2 += (pts[i, a] - cm[b0, s, a]) ** 2
                    if d2 <= reach[s] * reach[s]:
                        keep = True
                        break
            if keep:
                if n == idx.shape[0]:
                    grown = np.empty(2 * n, dtype=np.int64)
                    grown[:n] = idx[:n]
                    idx = grown
                idx[n] = i
                n += 1
        ptr[c + 1] = n
    return starts, ptr, idx[:n]


class ReachFilter:
    """The filter for one field: ``select(q (B, dof), pts (N, dim), limit)`` -> ``Reached`` or None when
    nothing would be dropped."""

    def __init__(self, field) -> None:
        from ...robots.kinematic_arrays import KinematicArrays

        robot = field.robot
        self.kin = KinematicArrays.from_robot(robot, np.float32)
        self.culling = field.bounds.arrays()
        self.classes = field.point_classes.arrays()
        hi = self.classes.p_hi
        self.sentinel = (hi + np.float32(1.0)).astype(np.float32)  # beyond the workspace bounds: OUTSIDE

    def select(self, q: np.ndarray, pts: np.ndarray, limit: float) -> "Reached | None":
        starts, ptr, idx = candidates_nb(q, pts, self.kin, self.culling, self.classes, np.float32(limit), np.float32(SPREAD), np.float32(SLACK))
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
