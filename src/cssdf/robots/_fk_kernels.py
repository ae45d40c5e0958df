"""Compiled per-configuration kinematics shared by the sphere kernel and the oracle (numba).

``fk`` fills every joint frame (``R (J, 3, 3)``, ``t (J, 3)``) of one configuration (``fk_of`` from a
``KinematicArrays`` pack); ``centre`` maps sphere s's local centre to the base frame; ``column`` and
``jacobians`` give the Jacobian columns of points rigidly on the chain. ``fk`` and ``centre`` work for
float32 and float64 ``q``.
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


@njit(cache=True, inline="always")
def fk_of(q, kin, R, t):  # pragma: no cover
    """``fk`` with the chain of a ``KinematicArrays`` pack (robots/kinematic_arrays.py)."""
    fk(q, kin.parent, kin.revolute, kin.P_R, kin.P_t, kin.P_K, kin.P_K2, kin.axis, R, t)


@njit(cache=True, inline="always")
def axis_world(R, axis, j, out):  # pragma: no cover
    for a in range(3):
        out[a] = R[j, a, 0] * axis[j, 0] + R[j, a, 1] * axis[j, 1] + R[j, a, 2] * axis[j, 2]


@njit(cache=True, inline="always")
def column(R, t, axis, revolute, j, c, col):  # pragma: no cover
    """Column j of a point's Jacobian (the point c rigidly on a body that joint j moves):
    ``a_j x (c - o_j)`` revolute, ``a_j`` prismatic (a_j: the joint axis in the base frame)."""
    aw = np.zeros(3, dtype=np.float32)
    axis_world(R, axis, j, aw)
    if revolute[j]:
        l0, l1, l2 = c[0] - t[j, 0], c[1] - t[j, 1], c[2] - t[j, 2]
        col[0], col[1], col[2] = aw[1] * l2 - aw[2] * l1, aw[2] * l0 - aw[0] * l2, aw[0] * l1 - aw[1] * l0
    else:
        col[0], col[1], col[2] = aw[0], aw[1], aw[2]


@njit(cache=True, inline="always")
def world_axes(R, axis, aw):  # pragma: no cover
    """``aw (J, 3)``: every joint axis in the base frame, once per configuration."""
    for j in range(aw.shape[0]):
        axis_world(R, axis, j, aw[j])


@njit(cache=True, inline="always")
def column_from(aw, t, revolute, j, c, col):  # pragma: no cover
    """``column`` with the base-frame axes ``aw`` already computed (``world_axes``)."""
    if revolute[j]:
        l0, l1, l2 = c[0] - t[j, 0], c[1] - t[j, 1], c[2] - t[j, 2]
        col[0], col[1], col[2] = (
            aw[j, 1] * l2 - aw[j, 2] * l1,
            aw[j, 2] * l0 - aw[j, 0] * l2,
            aw[j, 0] * l1 - aw[j, 1] * l0,
        )
    else:
        col[0], col[1], col[2] = aw[j, 0], aw[j, 1], aw[j, 2]


@njit(cache=True)
def jacobians(cm, moving, moves, R, t, axis, revolute, Jm):  # pragma: no cover
    """``Jm (S_moving, dof, 3)``: every moving sphere centre's Jacobian columns (0 where j does not move it)."""
    J = Jm.shape[1]
    aw = np.empty((J, 3), dtype=np.float32)
    world_axes(R, axis, aw)
    for s in range(cm.shape[0]):
        for j in range(J):
            if not moves[moving[s], j]:
                Jm[s, j, 0], Jm[s, j, 1], Jm[s, j, 2] = 0.0, 0.0, 0.0
            else:
                column_from(aw, t, revolute, j, cm[s], Jm[s, j])
