"""Compiled certified interval of the self term and the gradient of its ends (self_bounds.py)."""

from __future__ import annotations

import numpy as np
from numba import njit

from ..robots._fk_kernels import centre, fk
from ._cpu_first_order import column


@njit(cache=True)
def self_interval(q, call, selfb, dim, cap, gap_tol, out):  # pragma: no cover
    """The certified interval of the self term (self_bounds.py) -> ``lo, hi``, from every sphere's
    centre ``call (S, 3)``; ``out`` (int64, 4) receives how each end is given: ``kind_lo, kind_hi`` (0
    none, 1 face, 2 box, 3 pair) and ``arg_lo, arg_hi`` (face = joint * 2 + side, or the pair index)."""
    pi, pj, rsum, inv_pl, q_lo, q_hi = selfb
    J = q.shape[0]
    lim, face, box2 = np.float32(np.inf), 0, np.float32(0.0)
    for j in range(J):
        if q[j] - q_lo[j] < lim:
            lim, face = q[j] - q_lo[j], 2 * j
        if q_hi[j] - q[j] < lim:
            lim, face = q_hi[j] - q[j], 2 * j + 1
        e = max(q_lo[j] - q[j], q[j] - q_hi[j], np.float32(0.0))
        box2 += e * e
    minus, k_minus, plus, k_plus = np.float32(np.inf), 0, np.float32(np.inf), 0
    for k in range(pi.shape[0]):
        d2 = np.float32(0.0)
        for c in range(dim):
            d2 += (call[pi[k], c] - call[pj[k], c]) ** 2
        g = np.sqrt(d2) - rsum[k]
        if (g - gap_tol) * inv_pl[k] < minus:
            minus, k_minus = (g - gap_tol) * inv_pl[k], k
        if (g + gap_tol) * inv_pl[k] < plus:
            plus, k_plus = (g + gap_tol) * inv_pl[k], k
    if lim < 0:
        hi, out[1], out[3] = -np.sqrt(box2), 2, 0
    elif plus < 0:
        hi, out[1], out[3] = plus, 3, k_plus
    else:
        hi, out[1], out[3] = lim, 1, face
    if lim >= 0 and minus > 0:
        lo, out[0], out[2] = (lim, 1, face) if lim <= minus else (minus, 3, k_minus)
    else:
        lo, out[0], out[2] = np.float32(-cap), 0, 0
    return lo, hi


@njit(cache=True)
def self_gradient(q, R, t, kin, selfb, moves, dim, kind, arg, g_out):  # pragma: no cover
    """The derivative of the interval end ``(kind, arg)`` (self_bounds.SelfBounds.gradient)."""
    axis, revolute, body, local = kin[6], kin[1], kin[7], kin[8]
    pi, pj, rsum, inv_pl, q_lo, q_hi = selfb
    J = q.shape[0]
    for j in range(J):
        g_out[j] = 0.0
    if kind == 1:  # d(q_j - lo_j)/dq_j = +1, d(hi_j - q_j)/dq_j = -1
        g_out[arg // 2] = 1.0 if arg % 2 == 0 else -1.0
    elif kind == 2:
        e = np.empty(J, dtype=np.float32)
        n2 = np.float32(0.0)
        for j in range(J):
            e[j] = q[j] - min(max(q[j], q_lo[j]), q_hi[j])
            n2 += e[j] * e[j]
        n = max(np.sqrt(n2), np.float32(1e-12))
        for j in range(J):
            g_out[j] = -e[j] / n
    elif kind == 3:
        a, b = np.empty(3, dtype=np.float32), np.empty(3, dtype=np.float32)
        centre(R, t, body, local, pi[arg], a)
        centre(R, t, body, local, pj[arg], b)
        n = np.zeros(3, dtype=np.float32)
        norm = np.float32(0.0)
        for c in range(dim):
            n[c] = a[c] - b[c]
            norm += n[c] * n[c]
        norm = max(np.sqrt(norm), np.float32(1e-12))
        ca, cb = np.zeros(3, dtype=np.float32), np.zeros(3, dtype=np.float32)
        for j in range(J):
            ma, mb = moves[pi[arg], j], moves[pj[arg], j]
            if ma:
                column(R, t, axis, revolute, j, a, ca)
            if mb:
                column(R, t, axis, revolute, j, b, cb)
            acc = np.float32(0.0)
            for c in range(dim):
                acc += n[c] * ((ca[c] if ma else np.float32(0.0)) - (cb[c] if mb else np.float32(0.0)))
            g_out[j] = acc / norm * inv_pl[arg]


@njit(cache=True)
def clip_free(q, kin, selfb, dim, gap_tol):  # pragma: no cover
    """q outside the limits and ``clip(q)`` free of self-collision (every pair clear by gap_tol): then
    ``d_s = -|q - clip(q)|`` exactly (self_bounds.SelfBounds._clip_free)."""
    parent, revolute, P_R, P_t, P_K, P_K2, axis, body, local = kin[0], kin[1], kin[2], kin[3], kin[4], kin[5], kin[6], kin[7], kin[8]
    pi, pj, rsum, inv_pl, q_lo, q_hi = selfb
    J = q.shape[0]
    clip = np.empty(J, dtype=np.float32)
    for j in range(J):
        clip[j] = min(max(q[j], q_lo[j]), q_hi[j])
    R = np.empty((J, 3, 3), dtype=np.float32)
    t = np.empty((J, 3), dtype=np.float32)
    fk(clip, parent, revolute, P_R, P_t, P_K, P_K2, axis, R, t)
    a, b = np.empty(3, dtype=np.float32), np.empty(3, dtype=np.float32)
    for k in range(pi.shape[0]):
        centre(R, t, body, local, pi[k], a)
        centre(R, t, body, local, pj[k], b)
        d2 = np.float32(0.0)
        for c in range(dim):
            d2 += (a[c] - b[c]) ** 2
        if not np.sqrt(d2) - rsum[k] > gap_tol:
            return False
    return True
