"""A uniform grid over a point cloud, built once per cloud, so that the reach filter (rules/reach.py)
visits only the points near each link instead of the whole cloud for every group of configurations.

A planner asks hundreds of edge checks against one cloud, and an MPC horizon several groups against
the cloud of one step; the filter's pass over all ``N`` points and every link was as dear as the network
itself at 1e4 points (measured on the Panda bookshelves: 3.2 s of a 9.7 s planning profile). The grid
holds the points the filter may keep by distance (class ``EVALUATE``; rules/point_classes.py), counting
sorted by cell; ``always`` lists the points kept whatever the distance (``EVERYWHERE``). ``OUTSIDE``
points are in neither.

The grid only chooses which points are *tested*; the test is the filter's own, so the kept set is the
same as a full pass's (tests/field/rules/test_reach.py). A cell range is widened by one cell either side
of a ball's box, so float32 rounding at a cell border cannot leave a point untested.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from .point_classes import EVALUATE, EVERYWHERE, classify_nb

CELLS_PER_AXIS = 48  # along the cloud's longest extent: ~1e5 cells at most, a few points a cell


class CloudGrid(NamedTuple):
    """``origin (3,)``, ``inv_cell`` (1 / cell size, 1/m), ``dims (3,)`` cells per axis, ``start (C + 1,)``:
    the points of cell ``c`` are ``order[start[c]:start[c + 1]]``; ``always``: points kept at any distance."""

    origin: np.ndarray
    inv_cell: np.float32
    dims: np.ndarray
    start: np.ndarray
    order: np.ndarray
    always: np.ndarray


@njit(cache=True)
def _cell_of(p, origin, inv_cell, dims):  # pragma: no cover
    c = 0
    for a in range(3):
        x = p[a] if a < p.shape[0] else np.float32(0.0)
        k = int(np.floor((x - origin[a]) * inv_cell))
        k = min(max(k, 0), dims[a] - 1)
        c = c * dims[a] + k
    return c


@njit(cache=True)
def build_grid_nb(pts, classes, cells_per_axis):  # pragma: no cover
    """``pts (N, dim)`` float32 -> the grid's arrays (``CloudGrid`` fields, in order)."""
    N, dim = pts.shape[0], pts.shape[1]
    cls = np.empty(N, dtype=np.int8)
    classify_nb(pts, classes, cls)
    lo = np.zeros(3, dtype=np.float32)
    hi = np.zeros(3, dtype=np.float32)
    first = True
    for i in range(N):
        if cls[i] != EVALUATE:
            continue
        for a in range(dim):
            if first or pts[i, a] < lo[a]:
                lo[a] = pts[i, a]
            if first or pts[i, a] > hi[a]:
                hi[a] = pts[i, a]
        first = False
    extent = np.float32(1e-3)
    for a in range(dim):
        extent = max(extent, hi[a] - lo[a])
    inv_cell = np.float32(cells_per_axis) / extent
    dims = np.ones(3, dtype=np.int64)
    for a in range(dim):
        dims[a] = int((hi[a] - lo[a]) * inv_cell) + 1
    n_cells = dims[0] * dims[1] * dims[2]
    count = np.zeros(n_cells + 1, dtype=np.int64)
    cell = np.full(N, -1, dtype=np.int64)
    n_always = 0
    for i in range(N):
        if cls[i] == EVALUATE:
            cell[i] = _cell_of(pts[i], lo, inv_cell, dims)
            count[cell[i] + 1] += 1
        elif cls[i] == EVERYWHERE:
            n_always += 1
    for c in range(n_cells):
        count[c + 1] += count[c]
    order = np.empty(count[n_cells], dtype=np.int64)
    fill = count[:n_cells].copy()
    always = np.empty(n_always, dtype=np.int64)
    n_always = 0
    for i in range(N):  # increasing i within every cell
        if cell[i] >= 0:
            order[fill[cell[i]]] = i
            fill[cell[i]] += 1
        elif cls[i] == EVERYWHERE:
            always[n_always] = i
            n_always += 1
    return lo, inv_cell, dims, count, order, always


def build_grid(pts: np.ndarray, classes) -> CloudGrid:
    """The grid of ``pts (N, dim)`` float32 C-contiguous under the field's ``PointClassArrays``."""
    return CloudGrid(*build_grid_nb(pts, classes, np.float32(CELLS_PER_AXIS)))


@njit(cache=True, inline="always")
def cell_range(x, r, origin, inv_cell, dims, a):  # pragma: no cover
    """The cells along axis ``a`` that a ball of centre coordinate ``x`` and radius ``r`` can touch,
    widened by one each side: ``(first, last)`` inclusive."""
    k0 = int(np.floor((x - r - origin[a]) * inv_cell)) - 1
    k1 = int(np.floor((x + r - origin[a]) * inv_cell)) + 1
    return max(k0, 0), min(k1, dims[a] - 1)
