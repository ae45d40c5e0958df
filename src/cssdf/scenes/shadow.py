"""The space a depth camera's returns hide, filled with points: ``fill_shadow``.

Why: a depth camera sees the near side of what moves in the cell. Behind every return the space is
unknown, and a controller that treats it as free meets faces it was never shown (docs/control.md,
"Occlusion": the Panda's run 8, the arm closing on the box's hidden face while the seen faces read
0.07 rad). Treating the unknown as occupied to a depth the user can bound -- the thickness of what may
enter the cell -- turns that into a case the controller handles like any other cloud.

How: each return ``p`` is repeated behind itself along its camera ray ``r = (p - camera) / |p - camera|``
at ``p + k step r`` for ``k = 1 .. round(depth / step)``. Every point of the hidden volume (within
``depth`` of a return along its ray) lies within ``step / 2`` of a layer along the ray; across the ray the
layers keep the returns' own spacing, widened by the factor ``1 + depth / range`` at most (the rays
diverge).
"""

from __future__ import annotations

import numpy as np

from .._arrays import check_number
from ..errors import InvalidInputError, NonFiniteInputError, ShapeError
from .voxel import voxel_downsample


def fill_shadow(points: np.ndarray, camera: np.ndarray, depth: float, step: float, spacing: float | None = None) -> np.ndarray:
    """``points (N, 3)`` a camera's returns (finite, none at the camera), ``camera (3,)`` its position in
    the same frame, ``depth`` (m, >= 0) how far behind a return the space counts as occupied, ``step``
    (m, > 0) the spacing of the layers, ``spacing`` (m, optional) the layers thinned to one point per
    voxel of that side (``voxel_downsample``) -> ``(N + M, 3)``, the returns first, then the ``M <= N L``
    points of ``L = round(depth / step)`` layers behind them, in the returns' float dtype."""
    check_number("shadow depth", depth, False, "m")
    check_number("shadow step", step, True, "m")
    p = np.asarray(points)
    c = np.asarray(camera, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ShapeError(f"points must be (N, 3), got {p.shape}")
    if c.shape != (3,):
        raise ShapeError(f"camera must be a (3,) position, got {c.shape}")
    if not np.isfinite(c).all():
        raise NonFiniteInputError(f"camera must be finite, got {c}")
    if not np.issubdtype(p.dtype, np.floating):
        p = p.astype(np.float64)
    if not np.isfinite(p).all():
        raise NonFiniteInputError("points must be finite (drop a camera's invalid returns first)")
    layers = int(round(depth / step))
    if len(p) == 0 or layers == 0:
        return p
    p64 = p.astype(np.float64)
    ray = p64 - c
    rng = np.linalg.norm(ray, axis=1, keepdims=True)
    if np.any(rng == 0):
        raise InvalidInputError("a return lies at the camera's position: it has no ray")
    ray /= rng
    offsets = step * np.arange(1, layers + 1)
    behind = (p64[None] + offsets[:, None, None] * ray[None]).reshape(-1, 3).astype(p.dtype)
    if spacing is not None:
        behind = voxel_downsample(behind, spacing)
    return np.concatenate([p, behind])
