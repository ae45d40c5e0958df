"""The C-space slice a 2-DoF robot's viewer shows: the field over the whole joint box for the scene's
cloud (eq. 4), its zero level set, the current configuration and a path on it, as an RGB image."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..field.distance_field import DistanceField

SLICE_CELLS = 64  # per joint: 4 096 configurations, one batched query


@dataclass(frozen=True)
class CSpaceSlice:
    """``axis1 (n,)``, ``axis2 (n,)`` (rad), ``distance (n, n)`` (rad; [i, j] at (axis1[i], axis2[j]))."""

    axis1: np.ndarray
    axis2: np.ndarray
    distance: np.ndarray


def cspace_slice(field: DistanceField, cloud: np.ndarray, n: int = SLICE_CELLS) -> CSpaceSlice:
    """The field of a 2-DoF robot over its joint box for ``cloud (N, 2)``."""
    robot = field.robot
    lo, hi = robot.lower.numpy().astype(np.float64), robot.upper.numpy().astype(np.float64)
    a1, a2 = np.linspace(lo[0], hi[0], n), np.linspace(lo[1], hi[1], n)
    q = np.stack(np.meshgrid(a1, a2, indexing="ij"), -1).reshape(-1, 2)
    d = field.query(q, cloud if len(cloud) else None, grad=False).distance
    return CSpaceSlice(a1, a2, np.asarray(d, np.float64).reshape(n, n))


def slice_image(sl: CSpaceSlice, q: np.ndarray | None = None, path: np.ndarray | None = None) -> np.ndarray:
    """``(H, W, 3)`` uint8: the slice coloured by distance (red in collision), the zero level set in black,
    ``path (K, 2)`` in blue and ``q (2,)`` as a white dot."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg  # a dependency; imported here for import time
    from matplotlib.colors import TwoSlopeNorm
    from matplotlib.figure import Figure

    d = sl.distance
    fig = Figure(figsize=(3.2, 3.0), dpi=100)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_axes((0.16, 0.14, 0.8, 0.8))
    norm = TwoSlopeNorm(vmin=min(float(d.min()), -1e-3), vcenter=0.0, vmax=max(float(d.max()), 1e-3))
    extent = (sl.axis1[0], sl.axis1[-1], sl.axis2[0], sl.axis2[-1])
    ax.imshow(d.T, origin="lower", extent=extent, cmap="RdBu", norm=norm, aspect="auto")
    if d.min() < 0 < d.max():
        ax.contour(sl.axis1, sl.axis2, d.T, levels=[0.0], colors="k", linewidths=1)
    if path is not None and len(path):
        ax.plot(path[:, 0], path[:, 1], color="#1f4fd6", lw=1.5)
    if q is not None:
        ax.plot([q[0]], [q[1]], "o", color="white", mec="k", ms=6)
    ax.set_xlabel("q1 (rad)", fontsize=8)
    ax.set_ylabel("q2 (rad)", fontsize=8)
    ax.tick_params(labelsize=7)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()
