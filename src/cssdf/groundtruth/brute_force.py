"""Brute-force C-space distances for 2-DoF robots: a dense grid and exact Euclidean distance transforms.

The reference the planar oracle is validated against. A grid of ``n x n`` cell centres over the joint
box is labelled (colliding or not), and each cell's signed distance is the distance transform of the
other class minus half a cell (the boundary lies between the two nearest cell centres of opposite
classes), negative inside.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange
from scipy.ndimage import distance_transform_edt

from ..robots.robot import Robot
from ._kernels import centre, fk_of
from .oracle import oracle_for


@njit(parallel=True, cache=True)
def min_h(Q, kr, p, out_h, out_s):  # pragma: no cover
    """Per configuration, the smallest h_s (sphere vs point p) and its sphere."""
    J = Q.shape[1]
    S = kr.radius.shape[0]
    for m in prange(Q.shape[0]):
        R = np.empty((J, 3, 3))
        t = np.empty((J, 3))
        c = np.empty(3)
        fk_of(Q[m], kr, R, t)
        best, arg = np.inf, -1
        for s in range(S):
            centre(R, t, kr.body, kr.local, s, c)
            h = np.sqrt((c[0] - p[0]) ** 2 + (c[1] - p[1]) ** 2 + (c[2] - p[2]) ** 2) - kr.radius[s]
            if h < best:
                best, arg = h, s
        out_h[m], out_s[m] = best, arg


@njit(parallel=True, cache=True)
def _self_label(Q, kr, pairs, out):  # pragma: no cover
    """out[m] = configuration m self-collides (some checked pair overlaps)."""
    J = Q.shape[1]
    S = kr.radius.shape[0]
    for m in prange(Q.shape[0]):
        R = np.empty((J, 3, 3))
        t = np.empty((J, 3))
        fk_of(Q[m], kr, R, t)
        hit = False
        C = np.empty((S, 3))
        for s in range(S):
            centre(R, t, kr.body, kr.local, s, C[s])
        for k in range(pairs.shape[0]):
            i, j = pairs[k, 0], pairs[k, 1]
            d2 = (C[i, 0] - C[j, 0]) ** 2 + (C[i, 1] - C[j, 1]) ** 2 + (C[i, 2] - C[j, 2]) ** 2
            if d2 < (kr.radius[i] + kr.radius[j]) ** 2:
                hit = True
                break
        out[m] = hit


def grid_axes(robot: Robot, n: int) -> tuple[np.ndarray, float]:
    lo, hi = robot.lower.double().numpy(), robot.upper.double().numpy()
    cell = (hi[0] - lo[0]) / n
    return lo[0] + (np.arange(n) + 0.5) * cell, cell


def grid_configurations(robot: Robot, n: int) -> np.ndarray:
    axis, _ = grid_axes(robot, n)
    a, b = np.meshgrid(axis, axis, indexing="ij")
    return np.stack([a.ravel(), b.ravel()], 1)


def signed_edt(colliding: np.ndarray, cell: float) -> np.ndarray:
    out = distance_transform_edt(~colliding) * cell
    inside = distance_transform_edt(colliding) * cell
    return np.where(colliding, -(inside - 0.5 * cell), out - 0.5 * cell)


def point_grid(robot: Robot, p: np.ndarray, n: int) -> np.ndarray:
    """``(n, n)`` bool: the configuration grid cell collides with point ``p``."""
    kr = oracle_for(robot).kr
    h, s = np.empty(n * n), np.empty(n * n, dtype=np.int64)
    p3 = np.zeros(3)
    p3[: len(p)] = p
    min_h(grid_configurations(robot, n), kr, p3, h, s)
    return (h < 0).reshape(n, n)


def self_grid(robot: Robot, n: int) -> np.ndarray:
    """``(n, n)`` bool: the grid cell self-collides (the checked sphere pairs)."""
    orc = oracle_for(robot)
    out = np.empty(n * n, dtype=np.bool_)
    _self_label(grid_configurations(robot, n), orc.kr, orc.pairs, out)
    return out.reshape(n, n)
