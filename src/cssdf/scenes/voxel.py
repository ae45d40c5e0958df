"""Voxel downsampling of a point cloud: one point per occupied cube of side ``size``.

Why a controller wants it: near the arm every point within the truncation costs a network row per
predicted state (docs/query.md, "Speed"), and a depth camera returns a point every few millimetres. The
kept point is a measured one (the first of its voxel in the input order), not a centroid: a centroid of
a curved or noisy patch can sit off the surface. Every point of a densely sampled surface lies within
``size * sqrt(dim)`` of a kept point (its own voxel's diagonal), so a sphere of radius ``r`` can dip
at most ``r - sqrt(r^2 - dim size^2)`` past the surface without holding a kept point; the controller's
margin has to cover that (docs/control.md).
"""

from __future__ import annotations

import numpy as np

from ..errors import InvalidInputError

_OFFSET = 1 << 20  # voxel indices within +-2^20 (about +-20 km at 2 cm) pack into one int64


def voxel_size(size: float) -> float:
    """``size`` checked: a finite number > 0 (m)."""
    if isinstance(size, bool) or not isinstance(size, (int, float)) or not np.isfinite(size) or size <= 0:
        raise InvalidInputError(f"voxel size must be a finite number > 0 (m), got {size!r}")
    return float(size)


def voxel_downsample(points: np.ndarray, size: float) -> np.ndarray:
    """``points (N, dim)`` (dim 2 or 3, finite) -> ``(M, dim)``, M <= N, the first point of every occupied
    voxel of side ``size`` (m), in input order."""
    size = voxel_size(size)
    p = np.asarray(points)
    if len(p) == 0:
        return p
    cell = np.floor(p / size).astype(np.int64) + _OFFSET
    if np.any(cell < 0) or np.any(cell >= 2 * _OFFSET):
        raise InvalidInputError(f"points lie more than {_OFFSET * size:.0f} m from the origin for voxels of {size} m")
    key = cell[:, 0]
    for a in range(1, p.shape[1]):
        key = (key << 21) | cell[:, a]
    _, first = np.unique(key, return_index=True)
    return p[np.sort(first)]
