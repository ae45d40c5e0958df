"""Compiled per-configuration kinematics shared by the sphere kernel and the oracle (numba).

``fk`` fills every joint frame (``R (J, 3, 3)``, ``t (J, 3)``) of one configuration; ``centre`` maps
sphere s's local centre to the base frame. Works for float32 and float64 ``q``.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def fk(q, parent, revolute, P_R, P_t, P_K, P_K2, axis, R, t):  # pragma: no cover
    fk_upto(q, q.shape[0], parent, revolute, P_R, P_t, P_K, P_K2, axis, R, t)


@njit(cache=True, inline="always")
def fk_upto(q, n, parent, revolute, P_R, P_t, P_K, P_K2, axis, R, t):  # pragma: no cover
    """Frames of joints ``0 .. n-1`` only (joints are ordered parents first): what a sphere on body
    ``n - 1`` needs; the oracle's projections on one sphere or pair skip the rest of the chain."""
    M = np.empty((3, 3), dtype=R.dtype)
    for i in range(n):
        th = q[i]
        if revolute[i]:
            s, c1 = np.sin(th), 1.0 - np.cos(th)
            for a in range(3):
                for b in range(3):
                    M[a, b] = P_R[i, a, b] + s * P_K[i, a, b] + c1 * P_K2[i, a, b]
            l0, l1, l2 = P_t[i, 0], P_t[i, 1], P_t[i, 2]
        else:
            for a in range(3):
                for b in range(3):
                    M[a, b] = P_R[i, a, b]
            l0 = P_t[i, 0] + th * (P_R[i, 0, 0] * axis[i, 0] + P_R[i, 0, 1] * axis[i, 1] + P_R[i, 0, 2] * axis[i, 2])
            l1 = P_t[i, 1] + th * (P_R[i, 1, 0] * axis[i, 0] + P_R[i, 1, 1] * axis[i, 1] + P_R[i, 1, 2] * axis[i, 2])
            l2 = P_t[i, 2] + th * (P_R[i, 2, 0] * axis[i, 0] + P_R[i, 2, 1] * axis[i, 1] + P_R[i, 2, 2] * axis[i, 2])
        p = parent[i]
        if p < 0:
            for a in range(3):
                for b in range(3):
                    R[i, a, b] = M[a, b]
            t[i, 0], t[i, 1], t[i, 2] = l0, l1, l2
        else:
            for a in range(3):
                for b in range(3):
                    R[i, a, b] = R[p, a, 0] * M[0, b] + R[p, a, 1] * M[1, b] + R[p, a, 2] * M[2, b]
                t[i, a] = t[p, a] + R[p, a, 0] * l0 + R[p, a, 1] * l1 + R[p, a, 2] * l2


@njit(cache=True, inline="always")
def centre(R, t, body, local, s, out):  # pragma: no cover
    b = body[s]
    if b < 0:
        out[0], out[1], out[2] = local[s, 0], local[s, 1], local[s, 2]
    else:
        for a in range(3):
            out[a] = R[b, a, 0] * local[s, 0] + R[b, a, 1] * local[s, 1] + R[b, a, 2] * local[s, 2] + t[b, a]
