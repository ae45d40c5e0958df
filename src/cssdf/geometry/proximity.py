"""A per-cloud proximity structure for the sphere model: which spheres have a point near them.

Built once per cloud (``CloudProximity(points)``), compiled (numba). The cloud's bounding box is cut
into cubic cells of edge ``cell``; the points are counting-sorted by cell (``start``, ``sorted``), and
every cell holds ``dmap``: the Chebyshev distance, in cells, to the nearest cell that holds a point
(0 for such a cell), truncated at ``RINGS``. A location x in a cell with ``dmap = k >= 1`` sits inside a
cube of ``2k - 1`` cells a side that holds no point, so ``|x - p| >=`` the distance from x to that cube's
boundary for every point p: one lookup decides a sphere that is far from every point.

``sphere_clearance(grid, c, r, need)`` returns a lower bound on ``min_p |c - p| - r`` that is *exact
whenever it is below* ``need``: when the map cannot show ``>= need``, the cells overlapping the ball of
radius ``r + need`` are searched (cells farther than the best point found so far are skipped), so the
answer "is there a point within ``r + need`` of the centre" is never missed (tests/geometry/
test_proximity.py, against brute force). The compiled callers (planning/sphere_checks.py) call it per
sphere; ``clearances`` is the batched numpy entry.

A structure belongs to one cloud: ``CloudProximity.matches(points)`` says whether a given array is the
one it was built from (its dtype, shape and a hash of every byte compared), which the planners
use to build a new one when the cloud changes between calls.
"""

from __future__ import annotations

import math
import warnings
from typing import NamedTuple

import numpy as np
from numba import njit, prange

from .._arrays import check_float32_range, real_array
from ..errors import InputWarning, ShapeError

CELL = 0.04  # m: cell edge, about a Panda sphere's radius; coarser when the box would need more than MAX_CELLS
MAX_CELLS = 2_000_000
RINGS = 8  # the map's truncation, in cells: spheres farther than (RINGS - 1) * cell are not told apart
FAR = 1e9  # the clearance of a sphere when there is no point at all


class GridArrays(NamedTuple):
    """``origin (3,)`` the box's lower corner; ``cell`` (m); ``dims (3,)`` int64; ``start (C + 1,)``:
    the points of cell c are ``sorted[start[c]:start[c + 1]]``; ``sorted (N, 3)`` float64; ``dmap (C,)``
    int8; ``n``: how many points (0: no obstacles)."""

    origin: np.ndarray
    cell: float
    dims: np.ndarray
    start: np.ndarray
    sorted: np.ndarray
    dmap: np.ndarray
    n: int


@njit(cache=True)
def _build_nb(pts, cell, rings):  # pragma: no cover
    N = pts.shape[0]
    origin = np.empty(3)
    dims = np.ones(3, dtype=np.int64)
    for a in range(3):
        lo, hi = pts[0, a], pts[0, a]
        for i in range(N):
            lo = min(lo, pts[i, a])
            hi = max(hi, pts[i, a])
        origin[a] = lo - 1e-9
        dims[a] = int((hi - origin[a]) / cell) + 1
    C = dims[0] * dims[1] * dims[2]
    key = np.empty(N, dtype=np.int64)
    start = np.zeros(C + 1, dtype=np.int64)
    for i in range(N):
        k = 0
        for a in range(3):
            v = min(max(int((pts[i, a] - origin[a]) / cell), 0), dims[a] - 1)
            k = k * dims[a] + v
        key[i] = k
        start[k + 1] += 1
    for c in range(C):
        start[c + 1] += start[c]
    fill = start[:C].copy()
    out = np.empty((N, 3))
    for i in range(N):
        j = fill[key[i]]
        fill[key[i]] += 1
        for a in range(3):
            out[j, a] = pts[i, a]
    # the truncated Chebyshev distance to the nearest occupied cell, in three separable passes: along the
    # last axis a forward and a backward scan; along the others a min-max over the cells within reach
    d = np.empty(C, dtype=np.int8)
    n2 = dims[2]
    for row in range(0, C, n2):
        run = rings
        for k in range(n2):
            run = 0 if start[row + k + 1] > start[row + k] else min(run + 1, rings)
            d[row + k] = run
        run = rings
        for k in range(n2 - 1, -1, -1):
            run = 0 if d[row + k] == 0 else min(run + 1, rings)
            d[row + k] = min(d[row + k], run)
    tmp = np.empty(C, dtype=np.int8)
    for a in range(2):
        n_a = dims[a]
        s_a = dims[1] * dims[2] if a == 0 else dims[2]
        for c in range(C):
            i = (c // s_a) % n_a
            best = d[c]
            for t in range(1, min(rings, best)):
                if i - t >= 0 and max(t, d[c - t * s_a]) < best:
                    best = max(t, d[c - t * s_a])
                if i + t < n_a and max(t, d[c + t * s_a]) < best:
                    best = max(t, d[c + t * s_a])
                if best <= t + 1:
                    break
            tmp[c] = best
        d[:] = tmp
    return origin, dims, start, out, d


@njit(cache=True, inline="always")
def sphere_clearance(origin, h, dims, start, srt, dmap, n, c0, c1, c2, r, need):  # pragma: no cover
    """A lower bound on ``min_p |c - p| - r``, exact when below ``need`` (module doc); the grid's arrays
    are passed one by one (``GridArrays`` fields in order): a NamedTuple argument of an inlined function
    costs its arrays' reference counts at every call (measured: 35 ns a sphere)."""
    if n == 0:
        return FAR
    # outside the box: the distance to it bounds every point's; idx: the (clamped) cell of the centre
    out2 = 0.0
    i0, e = _axis_cell(c0 - origin[0], h, dims[0])
    out2 += e
    i1, e = _axis_cell(c1 - origin[1], h, dims[1])
    out2 += e
    i2, e = _axis_cell(c2 - origin[2], h, dims[2])
    out2 += e
    idx = (i0, i1, i2)
    c = (c0, c1, c2)
    if out2 > 0.0:
        lb = math.sqrt(out2)
        k0 = 0
    else:
        k0 = dmap[(i0 * dims[1] + i1) * dims[2] + i2]
        lb = _shell_bound(origin, h, c, idx, k0)
    if lb - r >= need:
        return lb - r
    # rings of cells about the centre's (clamped) cell, nearest first, from the first that holds a point;
    # a ring is searched only while its bound is below the best distance found (or r + need)
    R = r + need
    best2 = R * R
    found = False
    for k in range(max(k0, 0), max(dims[0], dims[1], dims[2])):
        if k >= 1 and out2 == 0.0:
            b = _shell_bound(origin, h, c, idx, k)
            if b * b >= best2:
                break
        elif k >= 1 and out2 + ((k - 1) * h) ** 2 >= best2:  # outside the box: ring k is this far at least
            break
        for i in range(idx[0] - k, idx[0] + k + 1):
            if i < 0 or i >= dims[0]:
                continue
            e0 = max(origin[0] + i * h - c0, 0.0, c0 - (origin[0] + (i + 1) * h))
            edge_i = i == idx[0] - k or i == idx[0] + k
            for j in range(idx[1] - k, idx[1] + k + 1):
                if j < 0 or j >= dims[1]:
                    continue
                e1 = max(origin[1] + j * h - c1, 0.0, c1 - (origin[1] + (j + 1) * h))
                if e0 * e0 + e1 * e1 >= best2:
                    continue
                row = (i * dims[1] + j) * dims[2]
                full = edge_i or j == idx[1] - k or j == idx[1] + k
                step = 1 if full else max(2 * k, 1)
                for l in range(idx[2] - k, idx[2] + k + 1, step):
                    if l < 0 or l >= dims[2]:
                        continue
                    e2 = max(origin[2] + l * h - c2, 0.0, c2 - (origin[2] + (l + 1) * h))
                    if e0 * e0 + e1 * e1 + e2 * e2 >= best2:
                        continue
                    for p in range(start[row + l], start[row + l + 1]):
                        d2 = (srt[p, 0] - c0) ** 2 + (srt[p, 1] - c1) ** 2 + (srt[p, 2] - c2) ** 2
                        if d2 < best2:
                            best2 = d2
                            found = True
    # not found: no point within r + need (need exactly: sqrt(R^2) - r may round below it), and the map's bound
    return math.sqrt(best2) - r if found else max(need, lb - r)


@njit(cache=True, inline="always")
def _axis_cell(x, h, n):  # pragma: no cover
    """The cell index along one axis of a coordinate ``x`` from the origin, clamped, and the squared
    distance outside the box along that axis."""
    if x < 0.0:
        return 0, x * x
    hi = n * h
    if x >= hi:
        return n - 1, (x - hi) * (x - hi)
    return min(int(x / h), n - 1), 0.0


@njit(cache=True, inline="always")
def _shell_bound(origin, h, c, idx, k):  # pragma: no cover
    """For a centre c inside cell ``idx``: the distance from c to the outside of the cube of cells within
    Chebyshev distance ``k - 1`` of its cell (0 for k = 0): no cell at distance >= k is nearer."""
    if k < 1:
        return 0.0
    lb = 1e30
    for a in range(3):
        x = c[a] - origin[a]
        lb = min(lb, x - (idx[a] - (k - 1)) * h, (idx[a] + k) * h - x)
    return lb


@njit(parallel=True, cache=True)
def _clearances_nb(g, centres, radius, need, out):  # pragma: no cover
    for i in prange(centres.shape[0]):
        out[i] = sphere_clearance(
            g.origin,
            g.cell,
            g.dims,
            g.start,
            g.sorted,
            g.dmap,
            g.n,
            centres[i, 0],
            centres[i, 1],
            centres[i, 2],
            radius[i],
            need,
        )


class CloudProximity:
    """The proximity structure of one cloud ``points (N, dim)`` (dim 2 or 3; 2-D points get z = 0).

    Rows with NaN or inf are dropped with an ``InputWarning`` (never used); an empty cloud gives a
    structure with no points (every clearance ``FAR``). ``cell`` (m) is the cell edge; it grows when the
    cloud's box would need more than ``MAX_CELLS`` cells (bounded memory for any cloud: about 11 bytes a
    cell and 32 a point)."""

    def __init__(self, points, cell: float = CELL) -> None:
        pts = real_array(points, "points", "an (N, 3) or (N, 2) array of points")
        if pts.ndim != 2 or pts.shape[1] not in (2, 3):
            raise ShapeError(f"points must have shape (N, 2) or (N, 3), got {tuple(pts.shape)}")
        pts = np.asarray(pts, np.float64)
        finite = np.isfinite(pts).all(axis=1)
        if not finite.all():
            warnings.warn(
                f"points: {int((~finite).sum())} of {len(pts)} rows hold NaN or inf and were dropped",
                InputWarning,
                stacklevel=2,
            )
            pts = pts[finite]
        check_float32_range(pts, "points")
        if pts.shape[1] == 2:
            pts = np.concatenate([pts, np.zeros((len(pts), 1))], axis=1)
        self.points = np.ascontiguousarray(pts)
        self._key = _key(points) if isinstance(points, np.ndarray) else None  # a tensor is never matched
        if not len(pts):
            self.grid = GridArrays(np.zeros(3), float(cell), np.ones(3, np.int64), np.zeros(2, np.int64),
                                   np.zeros((0, 3)), np.full(1, RINGS, np.int8), 0)  # fmt: skip
            return
        extent = np.maximum(pts.max(0) - pts.min(0), 1e-6)
        cell = max(float(cell), float(np.prod(extent + cell) / MAX_CELLS) ** (1 / 3))
        origin, dims, start, srt, dmap = _build_nb(self.points, cell, RINGS)
        self.grid = GridArrays(origin, float(cell), dims, start, srt, dmap, len(pts))

    def __len__(self) -> int:
        return self.grid.n

    def matches(self, points) -> bool:
        """Whether ``points`` (a numpy array) is the cloud this was built from: dtype, shape and a hash of
        every byte."""
        return self._key is not None and isinstance(points, np.ndarray) and _key(points) == self._key

    def clearances(self, centres, radius, need: float) -> np.ndarray:
        """``centres (M, 3)``, ``radius (M,)`` -> ``(M,)`` lower bounds on each sphere's clearance
        (distance to the nearest point minus the radius), exact below ``need`` (m)."""
        c = np.ascontiguousarray(centres, np.float64)
        r = np.ascontiguousarray(np.broadcast_to(np.asarray(radius, np.float64), (len(c),)))
        if c.ndim != 2 or c.shape[1] != 3:
            raise ShapeError(f"centres must have shape (M, 3), got {tuple(c.shape)}")
        out = np.empty(len(c))
        _clearances_nb(self.grid, c, r, float(need), out)
        return out

    def near(self, centres, radius) -> np.ndarray:
        """``centres (M, 3)``, ``radius (M,)`` -> the sorted indices (into ``self.points``) of the points within
        ``radius[i]`` of some ``centres[i]``."""
        c = np.ascontiguousarray(centres, np.float64)
        r = np.ascontiguousarray(np.broadcast_to(np.asarray(radius, np.float64), (len(c),)))
        mark = np.zeros(self.grid.n, dtype=np.bool_)
        if self.grid.n:
            _near_nb(self.grid, c, r, mark)
        return np.flatnonzero(mark[self._order]) if self.grid.n else np.zeros(0, np.int64)

    @property
    def _order(self) -> np.ndarray:
        """``sorted`` row k is ``points`` row ``_rank[k]``; ``_order[i]`` the sorted row of points row i."""
        if not hasattr(self, "_order_cache"):
            self._order_cache = _sorted_rank(self.points, self.grid)
        return self._order_cache


@njit(cache=True)
def _near_nb(g, centres, radius, mark):  # pragma: no cover
    h = g.cell
    for i in range(centres.shape[0]):
        R = radius[i]
        lo = np.empty(3, np.int64)
        hi = np.empty(3, np.int64)
        for a in range(3):
            lo[a] = max(int(math.floor((centres[i, a] - R - g.origin[a]) / h)), 0)
            hi[a] = min(int(math.floor((centres[i, a] + R - g.origin[a]) / h)), g.dims[a] - 1)
        for x in range(lo[0], hi[0] + 1):
            for y in range(lo[1], hi[1] + 1):
                row = (x * g.dims[1] + y) * g.dims[2]
                for z in range(lo[2], hi[2] + 1):
                    for p in range(g.start[row + z], g.start[row + z + 1]):
                        if not mark[p]:
                            d2 = 0.0
                            for a in range(3):
                                d2 += (g.sorted[p, a] - centres[i, a]) ** 2
                            if d2 <= R * R:
                                mark[p] = True


def _sorted_rank(points: np.ndarray, g: GridArrays) -> np.ndarray:
    """For every row of ``points``, its row in ``g.sorted`` (the build's counting sort is stable)."""
    h = g.cell
    k = np.clip(((points - g.origin) / h).astype(np.int64), 0, g.dims - 1)
    key = (k[:, 0] * g.dims[1] + k[:, 1]) * g.dims[2] + k[:, 2]
    order = np.argsort(key, kind="stable")  # sorted row j is points row order[j]
    rank = np.empty(len(points), np.int64)
    rank[order] = np.arange(len(points))
    return rank


def _key(points: np.ndarray) -> tuple:
    """A cloud's identity: dtype, shape and a hash of every byte (about 1 ms at 1e5 points), so that an
    edited cloud never meets the structure of the old one."""
    return (points.dtype.str, points.shape, hash(np.ascontiguousarray(points).tobytes()))
