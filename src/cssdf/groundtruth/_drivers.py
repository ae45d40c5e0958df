"""Batched oracle drivers (numba, parallel over samples): point distance d_c and self distance d_s.

Status codes per sample: 0 ok, 1 ok (limit-bound or trivially decided), 2 point unreachable (d = +cap),
3 point inside a sphere fixed to the base (always colliding, d = -cap), 4 no projection converged.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from ._kernels import TOL, centre, fk, free, norm_diff, touch


@njit(cache=True)
def _hash_start(q0, p, s, radius, hgrid, offsets, e_cfg, e_sph, Qh, Ch):  # pragma: no cover
    """The nearest hashed configuration (to q0) whose sphere s contains p, or -1."""
    origin, dx, dims = hgrid
    v0 = int(np.floor((p[0] - origin[0]) / dx))
    v1 = int(np.floor((p[1] - origin[1]) / dx))
    v2 = int(np.floor((p[2] - origin[2]) / dx))
    if v0 < 0 or v1 < 0 or v2 < 0 or v0 >= dims[0] or v1 >= dims[1] or v2 >= dims[2]:
        return -1
    v = (v0 * dims[1] + v1) * dims[2] + v2
    best, arg = np.inf, -1
    r2 = radius[s] * radius[s]
    for e in range(offsets[v], offsets[v + 1]):
        if e_sph[e] != s:
            continue
        c = e_cfg[e]
        d2 = (Ch[c, s, 0] - p[0]) ** 2 + (Ch[c, s, 1] - p[1]) ** 2 + (Ch[c, s, 2] - p[2]) ** 2
        if d2 >= r2:
            continue
        dq = norm_diff(Qh[c], q0)
        if dq < best:
            best, arg = dq, c
    return arg


@njit(parallel=True, cache=True)
def point_distance(Q0, P, kr, lip, reach, root, pert, hash_, iters, cap, out_d, out_qb, out_status):  # pragma: no cover
    body, radius = kr[7], kr[9]
    hgrid, offsets, e_cfg, e_sph, Qh, Ch = hash_
    M, J = Q0.shape
    S = radius.shape[0]
    E = pert.shape[0]
    for m in prange(M):
        q0 = Q0[m]
        p = P[m]
        R = np.empty((J, 3, 3))
        t = np.empty((J, 3))
        c = np.empty(3)
        tmp = np.empty(J)
        start = np.empty(J)
        fk(q0, kr[0], kr[1], kr[2], kr[3], kr[4], kr[5], kr[6], R, t)
        dp = np.sqrt((p[0] - root[0]) ** 2 + (p[1] - root[1]) ** 2 + (p[2] - root[2]) ** 2)
        h = np.empty(S)
        cand = np.zeros(S, dtype=np.bool_)
        inside, fixed_hit = False, False
        for s in range(S):
            centre(R, t, body, kr[8], s, c)
            h[s] = np.sqrt((c[0] - p[0]) ** 2 + (c[1] - p[1]) ** 2 + (c[2] - p[2]) ** 2) - radius[s]
            if body[s] < 0:
                if h[s] < 0:
                    fixed_hit = True
                continue
            if dp <= reach[s] + radius[s] + 1e-9:
                cand[s] = True
                if h[s] < 0:
                    inside = True
        out_qb[m, :] = q0
        if fixed_hit:
            out_d[m], out_status[m] = -cap, 3
            continue
        ns = 0
        for s in range(S):
            if cand[s]:
                ns += 1
        if ns == 0:
            out_d[m], out_status[m] = cap, 2
            continue
        cs = np.empty(ns, dtype=np.int64)
        k = 0
        for s in range(S):
            if cand[s]:
                cs[k] = s
                k += 1
        if inside:
            co = -np.ones(ns, dtype=np.int64)
            best = np.inf
            for e in range(E + 1):
                for j in range(J):
                    start[j] = q0[j] + (pert[e - 1, j] if e > 0 else 0.0)
                w = free(q0, start, kr, cs, co, p, False, q0, q0, iters, tmp)
                if w >= -1e-6:
                    dist = norm_diff(tmp, q0)
                    if dist < best:
                        best = dist
                        out_qb[m, :] = tmp
            if best < np.inf:
                out_d[m], out_status[m] = -best, 0
            else:
                out_d[m], out_status[m] = -cap, 4
            continue
        lb = np.empty(ns)
        for k in range(ns):
            lb[k] = h[cs[k]] / lip[cs[k]]
        order = np.argsort(lb)
        best = cap
        for kk in range(ns):
            k = order[kk]
            if lb[k] >= best:
                break
            s = cs[k]
            hs = _hash_start(q0, p, s, radius, hgrid, offsets, e_cfg, e_sph, Qh, Ch)
            for e in range(E + 2):
                if e == E + 1:
                    if hs < 0:
                        continue
                    start[:] = Qh[hs]
                else:
                    for j in range(J):
                        start[j] = q0[j] + (pert[e - 1, j] if e > 0 else 0.0)
                r = touch(q0, start, kr, s, -1, p, iters, tmp)
                if r < TOL:
                    dist = norm_diff(tmp, q0)
                    if dist < best:
                        best = dist
                        out_qb[m, :] = tmp
        out_d[m] = best
        out_status[m] = 0 if best < cap else 4


@njit(parallel=True, cache=True)
def self_distance(Q0, kr, pairs, pair_lip, lo, hi, pert, iters, out_d, out_qb, out_status):  # pragma: no cover
    body, radius, local = kr[7], kr[9], kr[8]
    M, J = Q0.shape
    NP = pairs.shape[0]
    E = pert.shape[0]
    for m in prange(M):
        q0 = Q0[m]
        R = np.empty((J, 3, 3))
        t = np.empty((J, 3))
        ci = np.empty(3)
        cj = np.empty(3)
        tmp = np.empty(J)
        start = np.empty(J)
        fk(q0, kr[0], kr[1], kr[2], kr[3], kr[4], kr[5], kr[6], R, t)
        g = np.empty(NP)
        inside = False
        for k in range(NP):
            centre(R, t, body, local, pairs[k, 0], ci)
            centre(R, t, body, local, pairs[k, 1], cj)
            g[k] = np.sqrt((ci[0] - cj[0]) ** 2 + (ci[1] - cj[1]) ** 2 + (ci[2] - cj[2]) ** 2) - radius[pairs[k, 0]] - radius[pairs[k, 1]]
            if g[k] < 0:
                inside = True
        lim, jlim, at = np.inf, 0, 0.0
        for j in range(J):
            if q0[j] - lo[j] < lim:
                lim, jlim, at = q0[j] - lo[j], j, lo[j]
            if hi[j] - q0[j] < lim:
                lim, jlim, at = hi[j] - q0[j], j, hi[j]
        if lim < 0:
            inside = True
        out_qb[m, :] = q0
        if inside:
            best = np.inf
            for e in range(E + 2):
                for j in range(J):
                    if e == E + 1:  # clipped into the limits
                        start[j] = min(max(q0[j], lo[j]), hi[j])
                    else:
                        start[j] = q0[j] + (pert[e - 1, j] if e > 0 else 0.0)
                w = free(q0, start, kr, pairs[:, 0].copy(), pairs[:, 1].copy(), ci, True, lo, hi, iters, tmp)
                if w >= -1e-6:
                    dist = norm_diff(tmp, q0)
                    if dist < best:
                        best = dist
                        out_qb[m, :] = tmp
            if best < np.inf:
                out_d[m], out_status[m] = -best, 0
            else:
                out_d[m], out_status[m] = -np.inf, 4
            continue
        best = lim
        out_qb[m, jlim] = at
        out_status[m] = 1
        lb = np.empty(NP)
        for k in range(NP):
            lb[k] = g[k] / pair_lip[k]
        order = np.argsort(lb)
        for kk in range(NP):
            k = order[kk]
            if lb[k] >= best:
                break
            for e in range(E + 1):
                for j in range(J):
                    start[j] = q0[j] + (pert[e - 1, j] if e > 0 else 0.0)
                r = touch(q0, start, kr, pairs[k, 0], pairs[k, 1], ci, iters, tmp)
                if r < TOL:
                    dist = norm_diff(tmp, q0)
                    if dist < best:
                        best = dist
                        out_qb[m, :] = tmp
                        out_status[m] = 0
        out_d[m] = best
