"""Compiled float64 geometry for the GAP_TOL shell, where float32 cannot decide a contact
(culling.CullingBounds.refine and self_bounds.py are the torch side)."""

from __future__ import annotations

import numpy as np
from numba import njit

from ..robots._fk_kernels import centre, fk


@njit(cache=True)
def centres64(q, kin, exact, out):  # pragma: no cover
    """Every sphere's centre ``out (S, 3)`` in float64 at the float32 configuration ``q`` (the GAP_TOL
    shell is decided in float64: culling.CullingBounds.refine, self_bounds.py)."""
    parent, revolute, body = kin[0], kin[1], kin[7]
    P_R, P_t, P_K, P_K2, axis, local = exact
    J = q.shape[0]
    R = np.empty((J, 3, 3))
    t = np.empty((J, 3))
    fk(q.astype(np.float64), parent, revolute, P_R, P_t, P_K, P_K2, axis, R, t)
    for k in range(body.shape[0]):
        centre(R, t, body, local, k, out[k])


@njit(cache=True, inline="always")
def moving_rows(c64, moving, dim):  # pragma: no cover
    """The moving spheres' rows of ``c64``, first ``dim`` coordinates."""
    out = np.empty((moving.shape[0], dim))
    for k in range(moving.shape[0]):
        for a in range(dim):
            out[k, a] = c64[moving[k], a]
    return out
