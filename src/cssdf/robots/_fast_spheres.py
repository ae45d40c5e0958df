"""A compiled (numba) kernel for sphere positions without gradients.

``Robot.spheres`` uses it when no gradient is needed (numpy input, or torch input that does not
require grad on the CPU): one pass per configuration, parallel over the batch, writing straight into
the ``(B, S, 4)`` output. The torch path stays the reference and the differentiable one; tests check
that both agree.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from ._fk_kernels import centre, fk_of


@njit(cache=True, inline="always")
def _one(qb, kin, out_b):  # pragma: no cover
    J = qb.shape[0]
    R = np.empty((J, 3, 3), dtype=qb.dtype)
    t = np.empty((J, 3), dtype=qb.dtype)
    c = np.empty(3, dtype=qb.dtype)
    fk_of(qb, kin, R, t)
    for s in range(kin.body.shape[0]):
        centre(R, t, kin.body, kin.local, s, c)
        out_b[s, 0], out_b[s, 1], out_b[s, 2], out_b[s, 3] = c[0], c[1], c[2], kin.radius[s]


@njit(parallel=True, cache=True)
def sphere_kernel(q, kin, out):  # pragma: no cover
    """``out (B, S, 4)``: every sphere's centre and radius at ``q (B, dof)``; ``kin`` a ``KinematicArrays``."""
    for b in prange(q.shape[0]):
        _one(q[b], kin, out[b])


@njit(cache=True)
def sphere_kernel_serial(q, kin, out):  # pragma: no cover
    """Small batches (a query's few configurations): no thread start-up."""
    for b in range(q.shape[0]):
        _one(q[b], kin, out[b])


@njit(parallel=True, cache=True)
def pairs_overlap_kernel(spheres, pairs, out):  # pragma: no cover
    """``out[b]``: some pair ``(i, j)`` of ``spheres (B, S, 4)`` overlaps (stops at the first)."""
    for b in prange(spheres.shape[0]):
        hit = False
        for k in range(pairs.shape[0]):
            i, j = pairs[k, 0], pairs[k, 1]
            d2 = 0.0
            for a in range(3):
                d2 += (spheres[b, i, a] - spheres[b, j, a]) ** 2
            rr = spheres[b, i, 3] + spheres[b, j, 3]
            if d2 < rr * rr:
                hit = True
                break
        out[b] = hit


@njit(parallel=True, cache=True)
def point_inside_kernel(spheres, points, out):  # pragma: no cover
    """``out[b]``: ``points[b]`` lies strictly inside some sphere of ``spheres (B, S, dim + 1)``
    (centres, radius last); the data pipeline's label, without a ``(B, S, dim)`` temporary."""
    dim = points.shape[1]
    for b in prange(spheres.shape[0]):
        hit = False
        for s in range(spheres.shape[1]):
            d2 = 0.0
            for a in range(dim):
                d2 += (spheres[b, s, a] - points[b, a]) ** 2
            if np.sqrt(d2) < spheres[b, s, dim]:
                hit = True
                break
        out[b] = hit


@njit(cache=True)
def count_inside(points, centre, reach, centres, radius):  # pragma: no cover
    """How many rows of ``points (N, dim)`` lie strictly inside a sphere ``(centres (K, dim), radius (K,))``;
    ``(centre, reach)`` bounds them all, so most points cost one distance."""
    dim = points.shape[1]
    n = 0
    for i in range(points.shape[0]):
        d2 = 0.0
        for a in range(dim):
            d2 += (points[i, a] - centre[a]) ** 2
        if d2 >= reach * reach:
            continue
        for k in range(radius.shape[0]):
            d2 = 0.0
            for a in range(dim):
                d2 += (points[i, a] - centres[k, a]) ** 2
            if d2 < radius[k] * radius[k]:
                n += 1
                break
    return n
