"""Compiled first-order estimate of the point term (first_order.py) and its exact gradient.

``e = min_s h_s / |grad h_s|`` with ``h_s = |p - c_s| - r_s`` and ``grad h_s = -J_s^T n``. Its gradient
needs the Hessian of ``h_s``: ``H[k, m] = (J_k . J_m - (n . J_k)(n . J_m)) / |p - c_s| - n . dJ_k/dq_m``,
where for two joints that both move the sphere ``dJ_k/dq_m = a_u x J_d`` (u the upstream joint of the
two, d the other; 0 if u is prismatic). Then ``grad e = grad h / |grad h| - h H grad h / |grad h|^3``.
The torch path gets the same by autograd (tests compare both, and finite differences).
"""

from __future__ import annotations

import numpy as np
from numba import njit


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


@njit(cache=True)
def jacobians(cm, moving, moves, R, t, axis, revolute, Jm):  # pragma: no cover
    """``Jm (S_moving, dof, 3)``: every moving sphere centre's Jacobian columns (0 where j does not move it)."""
    J = Jm.shape[1]
    aw = np.empty((J, 3), dtype=np.float32)  # the joint axes in the base frame, once
    for j in range(J):
        for a in range(3):
            aw[j, a] = R[j, a, 0] * axis[j, 0] + R[j, a, 1] * axis[j, 1] + R[j, a, 2] * axis[j, 2]
    for s in range(cm.shape[0]):
        for j in range(J):
            if not moves[moving[s], j]:
                Jm[s, j, 0], Jm[s, j, 1], Jm[s, j, 2] = 0.0, 0.0, 0.0
            elif revolute[j]:
                l0, l1, l2 = cm[s, 0] - t[j, 0], cm[s, 1] - t[j, 1], cm[s, 2] - t[j, 2]
                Jm[s, j, 0] = aw[j, 1] * l2 - aw[j, 2] * l1
                Jm[s, j, 1] = aw[j, 2] * l0 - aw[j, 0] * l2
                Jm[s, j, 2] = aw[j, 0] * l1 - aw[j, 1] * l0
            else:
                Jm[s, j, 0], Jm[s, j, 1], Jm[s, j, 2] = aw[j, 0], aw[j, 1], aw[j, 2]


@njit(cache=True)
def estimate(p, cm, Jm, radius):  # pragma: no cover
    """``(e, s)``: the smallest ``h_s / |J_s^T n_s|`` over the moving spheres and its sphere."""
    dim, J = p.shape[0], Jm.shape[1]
    best, arg = np.float32(np.inf), 0
    for s in range(cm.shape[0]):
        d2 = np.float32(0.0)
        for a in range(dim):
            d2 += (p[a] - cm[s, a]) ** 2
        dist = np.sqrt(d2)
        inv = np.float32(1.0) / max(dist, np.float32(1e-12))
        gn2 = np.float32(0.0)
        for j in range(J):
            acc = np.float32(0.0)
            for a in range(dim):
                acc += (p[a] - cm[s, a]) * inv * Jm[s, j, a]
            gn2 += acc * acc
        e = (dist - radius[s]) / max(np.sqrt(gn2), np.float32(1e-9))
        if e < best:
            best, arg = e, s
    return best, arg


@njit(cache=True, inline="always")
def unit_towards(p, cm, s, n):  # pragma: no cover
    """``n`` := the unit vector from sphere s's centre to p (first ``dim`` entries); returns the distance."""
    d2 = np.float32(0.0)
    for a in range(p.shape[0]):
        n[a] = p[a] - cm[s, a]
        d2 += n[a] * n[a]
    dist = max(np.sqrt(d2), np.float32(1e-12))
    for a in range(p.shape[0]):
        n[a] /= dist
    return dist


@njit(cache=True)
def estimate_gradient(p, cm, Jm, s, radius, sphere, moves, anc, R, axis, revolute, g_out):  # pragma: no cover
    """``de/dq`` for the estimate's sphere s (module doc) into ``g_out (dof,)``."""
    dim, J = p.shape[0], Jm.shape[1]
    n = np.zeros(3, dtype=np.float32)
    dist = unit_towards(p, cm, s, n)
    nJ = np.zeros(J, dtype=np.float32)  # n . J_k = -grad h_k
    for k in range(J):
        for a in range(dim):
            nJ[k] += n[a] * Jm[s, k, a]
    gn2 = np.float32(0.0)
    for k in range(J):
        gn2 += nJ[k] * nJ[k]
    gn = max(np.sqrt(gn2), np.float32(1e-9))
    h = dist - radius[s]
    aw = np.zeros(3, dtype=np.float32)
    for k in range(J):
        Hg = np.float32(0.0)  # (H grad h)_k
        for m in range(J):
            if not (moves[sphere[s], k] and moves[sphere[s], m]):
                continue
            JJ = np.float32(0.0)
            for a in range(dim):
                JJ += Jm[s, k, a] * Jm[s, m, a]
            hkm = (JJ - nJ[k] * nJ[m]) / dist
            u, d = (k, m) if (k == m or anc[m, k]) else (m, k)
            if revolute[u]:
                axis_world(R, axis, u, aw)
                c0 = aw[1] * Jm[s, d, 2] - aw[2] * Jm[s, d, 1]
                c1 = aw[2] * Jm[s, d, 0] - aw[0] * Jm[s, d, 2]
                c2 = aw[0] * Jm[s, d, 1] - aw[1] * Jm[s, d, 0]
                cr = (c0, c1, c2)
                for a in range(dim):
                    hkm -= n[a] * cr[a]
            Hg += hkm * (-nJ[m])
        g_out[k] = -nJ[k] / gn - h * Hg / (gn * gn * gn)


# Deep in a sphere the estimate means nothing (at the centre n is undefined and |grad h| arbitrary): it is
# faded out between a quarter and half of the sphere's radius deep, whatever |e| says. Defined here, in
# the compiled module, so that changing them invalidates numba's cache; first_order.py imports them.
DEPTH_FULL, DEPTH_NONE = 0.25, 0.5


@njit(cache=True, inline="always")
def _smooth_off(t):  # pragma: no cover
    """``(value, d value / dt)`` of 1 - smoothstep(t) on [0, 1]."""
    if t <= 0:
        return np.float32(1.0), np.float32(0.0)
    if t >= 1:
        return np.float32(0.0), np.float32(0.0)
    return np.float32(1.0) - t * t * (np.float32(3.0) - np.float32(2.0) * t), np.float32(-6.0) * t * (np.float32(1.0) - t)


@njit(cache=True, inline="always")
def weight(e, x, blend):  # pragma: no cover
    """``(w, dw/de, dw/dx)`` of first_order.Blend.weight; ``blend = (full, none, inside_full, inside_none)``."""
    full, none = (blend[0], blend[1]) if e >= 0 else (blend[2], blend[3])
    if none <= 0:
        return np.float32(0.0), np.float32(0.0), np.float32(0.0)
    span = none - full
    we, dwe = _smooth_off((abs(e) - full) / span)
    dspan = np.float32(DEPTH_NONE - DEPTH_FULL)
    wd, dwd = _smooth_off((x - np.float32(DEPTH_FULL)) / dspan)
    sign = np.float32(1.0) if e > 0 else np.float32(-1.0)
    return we * wd, dwe / span * sign * wd, we * dwd / dspan


@njit(cache=True, inline="always")
def depth_ratio(p, cm, s, radius):  # pragma: no cover
    """``x = (r_s - |p - c_s|) / r_s``: how deep sphere s holds p, over its radius (<= 0 outside)."""
    d2 = np.float32(0.0)
    for a in range(p.shape[0]):
        d2 += (p[a] - cm[s, a]) ** 2
    return (radius[s] - np.sqrt(d2)) / radius[s]


@njit(cache=True)
def depth_gradient(p, cm, Jm, s, radius, g_out):  # pragma: no cover
    """``dx/dq = (n . J_k) / r_s`` (x = -h_s / r_s, grad h_s = -J_s^T n)."""
    n = np.zeros(3, dtype=np.float32)
    unit_towards(p, cm, s, n)
    for k in range(Jm.shape[1]):
        acc = np.float32(0.0)
        for a in range(p.shape[0]):
            acc += n[a] * Jm[s, k, a]
        g_out[k] = acc / radius[s]
