"""The rules that decide a point without the network (docs/query.md):

- ``OUTSIDE``: beyond the robot's certified workspace bounds no sphere can ever reach it, so its value is
  the self term ``d_s`` (eq. 3 with ``d_c > d_s``);
- ``EVERYWHERE``: it collides in every configuration (groundtruth/everywhere.py: inside a root-link
  sphere for every root-joint angle, and with ``fixed_links=True`` inside a sphere of a link no joint
  moves), so ``d_c = -cap``;
- ``EVALUATE``: every other point, which the culling bounds and the network decide.

``PointClasses.masks`` (torch) and ``classify_nb`` (numba) are the two engines' forms.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch
from numba import njit

from ..._arrays import contiguous_f32
from ...groundtruth.everywhere import Everywhere

EVALUATE, OUTSIDE, EVERYWHERE = 0, 1, 2


class PointClassArrays(NamedTuple):
    """The workspace bounds ``p_lo, p_hi (dim,)`` and the everywhere spheres (``Everywhere``: ``origin,
    axis (K, 3)``, ``rho, z, radius (K,)``), float32, as ``classify_nb`` reads them."""

    p_lo: np.ndarray
    p_hi: np.ndarray
    origin: np.ndarray
    axis: np.ndarray
    rho: np.ndarray
    z: np.ndarray
    radius: np.ndarray


class PointClasses:
    def __init__(self, robot, fixed_links: bool) -> None:
        lo, hi = robot.workspace_bounds
        self.p_lower, self.p_upper = lo.float(), hi.float()
        self.everywhere = Everywhere(robot, fixed_links=fixed_links)

    def to(self, device) -> "PointClasses":
        self.p_lower, self.p_upper = self.p_lower.to(device), self.p_upper.to(device)
        self.everywhere.to(device)
        return self

    def masks(self, pts: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``pts (1|B, N, dim)`` -> ``outside, everywhere (1|B, N)`` bool."""
        outside = ((pts < self.p_lower) | (pts > self.p_upper)).any(-1)
        return outside, self.everywhere.mask(pts)

    def arrays(self) -> PointClassArrays:
        return PointClassArrays(contiguous_f32(self.p_lower), contiguous_f32(self.p_upper), *self.everywhere.arrays())


@njit(cache=True)
def classify_nb(pts, pc, cls):  # pragma: no cover
    """``cls[i]`` := point i's class (``OUTSIDE`` takes precedence); returns the number of ``EVALUATE``
    points. ``pc`` a ``PointClassArrays``."""
    p_lo, p_hi, origin, axis, rho_c, z_c, radius = pc.p_lo, pc.p_hi, pc.origin, pc.axis, pc.rho, pc.z, pc.radius
    dim, todo = pts.shape[1], 0
    v = np.zeros(3, dtype=np.float32)
    for i in range(pts.shape[0]):
        cls[i] = EVALUATE
        for a in range(dim):
            if pts[i, a] < p_lo[a] or pts[i, a] > p_hi[a]:
                cls[i] = OUTSIDE
        if cls[i] == EVALUATE:
            for s in range(radius.shape[0]):
                zp = np.float32(0.0)
                for a in range(3):
                    v[a] = (pts[i, a] if a < dim else np.float32(0.0)) - origin[s, a]
                    zp += v[a] * axis[s, a]
                r2 = np.float32(0.0)
                for a in range(3):
                    r2 += (v[a] - zp * axis[s, a]) ** 2
                if (np.sqrt(r2) + rho_c[s]) ** 2 + (zp - z_c[s]) ** 2 < radius[s] * radius[s]:
                    cls[i] = EVERYWHERE
        todo += cls[i] == EVALUATE
    return todo
