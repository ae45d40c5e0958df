"""Compiled (numba) CPU query: eq. 3-4 with the certified culling of query.py, one configuration per
thread, in one call.

Why: on the CPU a query of a few points is dominated by per-operation dispatch, not arithmetic (the
torch path issues ~150 operations for one point; the network itself is ~10 us). This kernel runs
the same rules (docs/query.md) without dispatch: forward kinematics, the per-link then per-sphere
bound, the first-16 / threshold culling, the network on the evaluated rows (``_cpu_net``), eq. 4,
and the deciding pair's gradient (network, or the bound's where the bound decided). A row's network
value does not depend on the rows evaluated with it, so culled and unculled answers are bit for bit
equal. The torch path (query.py) stays the reference and serves every other device; tests check that
both agree.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..robots._fk_kernels import centre, fk
from ._cpu_escape import escape_one
from ._cpu_escape import escaped as _escaped
from ._cpu_escape import keep_extremes as _keep_extremes
from ._cpu_first_order import column, depth_gradient, depth_ratio, estimate, estimate_gradient, jacobians, unit_towards, weight
from ._cpu_net import CHUNK, encode, evaluate_rows, row_gradient
from ._cpu_self_bounds import clip_free, self_gradient, self_interval
from ._cpu_shell import centres64 as _centres64
from ._cpu_shell import moving_rows as _moving_rows


@njit(cache=True, inline="always")
def _rows4(n):  # pragma: no cover
    """Rows of a buffer for ``n`` rows evaluated CHUNK at a time, padded to four."""
    m = min(n, CHUNK)
    return max(4, m + 3 - (m + 3) % 4)


@njit(cache=True, inline="always")
def _rule(d_s, raw, lb, ub, margin, neg_cap):  # pragma: no cover
    """Rules 3-4 of query.py: ``eq3(d_s, clamp(raw, LB, UB))`` (LB > 0 / UB < 0), never below -cap,
    exactly d_s where LB > d_s + margin."""
    if lb > 0 and lb > d_s + margin:
        return d_s
    d_c = max(max(raw, lb) if lb > 0 else (min(raw, ub) if ub < 0 else raw), neg_cap)
    if d_s < 0 and d_c < 0:
        return max(d_s, d_c)
    return min(d_s, d_c)


@njit(cache=True)
def _classify(pts, p_lo, p_hi, every, cls):  # pragma: no cover
    """Per point: 0 evaluate, 1 outside the workspace bounds, 2 collides in every configuration
    (everywhere.py: inside a base sphere, or inside a root-link sphere for every root-joint angle).
    Returns the number of class-0 points."""
    origin, axis, rho_c, z_c, radius = every
    dim, todo = pts.shape[1], 0
    v = np.zeros(3, dtype=np.float32)
    for i in range(pts.shape[0]):
        cls[i] = 0
        for a in range(dim):
            if pts[i, a] < p_lo[a] or pts[i, a] > p_hi[a]:
                cls[i] = 1
        if cls[i] == 0:
            for s in range(radius.shape[0]):
                zp = np.float32(0.0)
                for a in range(3):
                    v[a] = (pts[i, a] if a < dim else np.float32(0.0)) - origin[s, a]
                    zp += v[a] * axis[s, a]
                r2 = np.float32(0.0)
                for a in range(3):
                    r2 += (v[a] - zp * axis[s, a]) ** 2
                if (np.sqrt(r2) + rho_c[s]) ** 2 + (zp - z_c[s]) ** 2 < radius[s] * radius[s]:
                    cls[i] = 2
        todo += cls[i] == 0
    return todo


@njit(cache=True, inline="always")
def _bound(p, c, radius, inv_lip, gap_tol):  # pragma: no cover
    """``min_k max(|p - c_k| - r_k - tol, 0) / lip_k`` over the spheres (or link spheres) ``c``, and
    the k that gives it."""
    best, arg = np.float32(np.inf), 0
    for k in range(c.shape[0]):
        d2 = np.float32(0.0)
        for a in range(p.shape[0]):
            d2 += (p[a] - c[k, a]) ** 2
        gap = np.sqrt(d2) - (radius[k] + gap_tol)
        v = (gap if gap > 0 else np.float32(0.0)) * inv_lip[k]
        if v < best:
            best, arg = v, k
    return best, arg


@njit(cache=True)
def _bounds(p, c, radius, inv_lip, gap_tol):  # pragma: no cover
    """The per-sphere ``LB = min_k max(|p - c_k| - (r_k + tol), 0) / lip_k`` and ``UB = min_k
    min(|p - c_k| - (r_k - tol), 0) / lip_k`` (culling.CullingBounds.fine), with the k of each."""
    lb, k_lb, ub, k_ub = np.float32(np.inf), 0, np.float32(0.0), 0
    for k in range(c.shape[0]):
        d2 = np.float32(0.0)
        for a in range(p.shape[0]):
            d2 += (p[a] - c[k, a]) ** 2
        dist = np.sqrt(d2)
        gap = dist - (radius[k] + gap_tol)
        v = (gap if gap > 0 else np.float32(0.0)) * inv_lip[k]
        if v < lb:
            lb, k_lb = v, k
        gap = dist - (radius[k] - gap_tol)
        v = (gap if gap < 0 else np.float32(0.0)) * inv_lip[k]
        if v < ub:
            ub, k_ub = v, k
    return lb, k_lb, ub, k_ub


@njit(cache=True)
def _bound_gradient(p, cm, s, inv_lip, sphere, moves, R, t, axis, revolute, g_out):  # pragma: no cover
    """``dLB/dq = -n^T J_s / lip_s`` for the sphere s that gives a nonzero bound (LB or UB: both are
    ``(|p - c_s| - r_s -+ tol) / lip_s`` there; n: unit vector c_s -> p)."""
    dim = p.shape[0]
    n = np.zeros(3, dtype=np.float32)
    unit_towards(p, cm, s, n)
    col = np.zeros(3, dtype=np.float32)
    for j in range(g_out.shape[0]):
        g_out[j] = 0.0
        if not moves[sphere[s], j]:
            continue
        column(R, t, axis, revolute, j, cm[s], col)
        acc = np.float32(0.0)
        for a in range(dim):
            acc += n[a] * col[a]
        g_out[j] = -acc * inv_lip[s]


@njit(cache=True, inline="always")
def _mix(p, raw, cm, Jm, radius, blend):  # pragma: no cover
    """The network's value blended with the first-order estimate (first_order.Blend.mix)."""
    if blend[1] <= 0:
        return raw
    e, s = estimate(p, cm[:, : p.shape[0]], Jm, radius)
    w = weight(e, depth_ratio(p, cm, s, radius), blend)[0]
    return w * e + (1 - w) * raw


@njit(cache=True)
def _smallest(key, cls, first, sel):  # pragma: no cover
    """Indices of the ``first`` smallest keys among class-0 points (insertion into a sorted buffer)."""
    vals = np.full(first, np.inf, dtype=np.float32)
    n = 0
    for i in range(key.shape[0]):
        if cls[i] != 0:
            continue
        v = key[i]
        if n == first:
            if v >= vals[first - 1]:
                continue
            k = first - 1  # the largest kept one drops out
        else:
            k = n
            n += 1
        while k > 0 and vals[k - 1] > v:
            vals[k], sel[k] = vals[k - 1], sel[k - 1]
            k -= 1
        vals[k], sel[k] = v, i
    return n


@njit(cache=True)
def _link_spheres(cm, group_of, n_groups):  # pragma: no cover
    """Centres of the per-link bounding spheres: the mean of each link's (rigidly attached) centres."""
    gc = np.zeros((n_groups, 3), dtype=np.float32)
    count = np.zeros(n_groups, dtype=np.float32)
    for k in range(cm.shape[0]):
        count[group_of[k]] += 1
        for a in range(3):
            gc[group_of[k], a] += cm[k, a]
    for g in range(n_groups):
        for a in range(3):
            gc[g, a] /= count[g]
    return gc


@njit(cache=True)
def _round_two(pts, cls, chosen, key, lb, ub, vals, cm, geo, d_s, margin, rows):  # pragma: no cover
    """After the first round: settle or select every other class-0 point. Skipped: coarse or fine
    ``LB > max(u, 0) + margin`` (then d_c > 0 and the value >= min(d_s, LB) > u); rule 4 settles
    ``LB > d_s + margin`` without the network. Returns how many points ``rows`` holds for it."""
    radius_m, inv_lip, gap_tol = geo[0], geo[1], geo[2]
    dim = pts.shape[1]
    u = np.float32(np.inf)
    for i in range(pts.shape[0]):
        u = min(u, vals[i])
    thr = max(min(d_s, u), np.float32(0.0)) + margin
    neg = d_s < 0  # self-collision: eq. 4 may take the max branch, nothing is skipped
    n = 0
    for i in range(pts.shape[0]):
        if cls[i] != 0 or chosen[i]:
            continue
        c = key[i]  # the per-link bound, <= the per-sphere one
        if c > 0 and c > d_s + margin:
            vals[i] = d_s
            continue
        if not (c <= thr or neg):
            continue
        lb[i], _, ub[i], _ = _bounds(pts[i], cm[:, :dim], radius_m, inv_lip, gap_tol)
        if lb[i] > 0 and lb[i] > d_s + margin:
            vals[i] = d_s
        elif lb[i] <= thr or neg:
            rows[n] = i
            n += 1
    return n


@njit(cache=True)
def _eq4(vals, d_s):  # pragma: no cover
    """Max if every value is negative, else min; index -1 where the self term's value decides."""
    all_neg, vmin, imin, vmax, imax = True, np.float32(np.inf), -1, np.float32(-np.inf), -1
    for i in range(vals.shape[0]):
        v = vals[i]
        if not v < 0:
            all_neg = False
        if v < vmin:
            vmin, imin = v, i
        if v > vmax:
            vmax, imax = v, i
    dist, idx = (vmax, imax) if all_neg else (vmin, imin)
    if vals.shape[0] == 0 or dist == d_s:
        return d_s, -1
    return dist, idx


@njit(cache=True)
def _query_one(q, pts, kin, geo, selfb, qnet, net, rules, exact, g_out):  # pragma: no cover
    """One configuration: ``(distance, index, network rows)``; the gradient into ``g_out``."""
    parent, revolute, P_R, P_t, P_K, P_K2, axis, body, local, moving, anc = kin
    radius_m, inv_lip, gap_tol, p_lo, p_hi, e_origin, e_axis, e_rho, e_z, e_radius, group_of, group_radius, group_inv_lip, moves = geo
    centre_q, half_q, Wq_t, fv = qnet
    freqs, Wp_t, Ws, Wts, w_head, code, residual = net[2], net[3], net[5], net[6], net[8], net[10], net[11]
    margin, cap, cull, first, grad, blend, esc = rules
    none = blend[1]  # 0: the first-order blend is off
    neg_cap = np.float32(-cap)  # float32, as stored: the fixed-point test below compares equal
    J, N, W, dim = q.shape[0], pts.shape[0], Wq_t.shape[1], pts.shape[1]
    R = np.empty((J, 3, 3), dtype=np.float32)
    t = np.empty((J, 3), dtype=np.float32)
    fk(q, parent, revolute, P_R, P_t, P_K, P_K2, axis, R, t)
    call = np.empty((body.shape[0], 3), dtype=np.float32)  # every sphere's centre (the self term's pairs)
    for k in range(body.shape[0]):
        centre(R, t, body, local, k, call[k])
    cm = np.empty((moving.shape[0], 3), dtype=np.float32)
    for k in range(moving.shape[0]):
        cm[k] = call[moving[k]]
    enc_q = np.empty(Wq_t.shape[0], dtype=np.float32)
    encode(q, centre_q, half_q, freqs, enc_q)
    fq = np.zeros(W, dtype=np.float32)
    for e in range(enc_q.shape[0]):
        for j in range(W):
            fq[j] += enc_q[e] * Wq_t[e, j]
    cls = np.empty(N, dtype=np.int8)
    todo = _classify(pts, p_lo, p_hi, (e_origin, e_axis, e_rho, e_z, e_radius), cls)
    lb = np.full(N, np.nan, dtype=np.float32)  # the per-sphere bounds, where computed
    ub = np.full(N, np.nan, dtype=np.float32)
    rows = np.empty(max(todo, first) + 1, dtype=np.int64)
    rows[0] = -1  # round 1: the self term and the points of smallest bound (every point without culling)
    staged = cull and todo > first
    key = np.empty(N if staged else 0, dtype=np.float32)
    if staged:
        gc = _link_spheres(cm, group_of, group_radius.shape[0])
        for i in range(N):
            if cls[i] == 0:
                key[i] = _bound(pts[i], gc[:, :dim], group_radius, group_inv_lip, gap_tol)[0]
        n1 = _smallest(key, cls, first, rows[1:])
    else:
        n1 = 0
        for i in range(N):
            if cls[i] == 0:
                n1 += 1
                rows[n1] = i
    chosen = np.zeros(N, dtype=np.bool_)
    for r in range(1, n1 + 1):
        lb[rows[r]], _, ub[rows[r]], _ = _bounds(pts[rows[r]], cm[:, :dim], radius_m, inv_lip, gap_tol)
        chosen[rows[r]] = True
    L, m1 = Ws.shape[0], _rows4(n1 + 1)  # buffers no larger than needed: allocation shows in small queries
    bufs = (np.empty((m1, W), np.float32), np.empty((L, m1, W), np.float32), np.empty((m1, W), np.float32),
            np.empty((L, m1, W), np.float32), np.empty((m1, W), np.float32), np.empty(Wp_t.shape[0], np.float32))
    out = np.empty(CHUNK, np.float32)
    rawv = np.full(N, np.nan, dtype=np.float32)
    d_s_net = evaluate_rows(rows, n1 + 1, pts, fq, fv, net, bufs, True, out, rawv)
    ends = np.zeros(4, dtype=np.int64)
    s_lo, s_hi = self_interval(q, call, selfb, dim, cap, gap_tol, ends)
    c64 = np.empty((body.shape[0] if ends[0] == 0 and ends[1] == 1 else 0, 3))  # float64 centres, when a shell needs them
    c64m = np.empty((0, dim))  # ... and those of the moving spheres
    if c64.shape[0]:  # a pair within GAP_TOL of touching: decided in float64, no tolerance (self_bounds.py)
        _centres64(q, kin, exact, c64)
        lo64, hi64 = self_interval(q, c64, selfb, dim, cap, 0.0, ends)
        s_lo, s_hi = np.float32(lo64), np.float32(hi64)
    if ends[1] == 2 and clip_free(q, kin, selfb, dim, gap_tol):  # outside the limits, clip(q) free: exact
        s_lo, ends[0], ends[2] = s_hi, 2, 0
    d_s = min(max(d_s_net, s_lo), s_hi)  # certified: the true self term lies inside
    kept = rows[: min(CHUNK, n1 + 1)].copy()  # the points whose pre-activations stay in bufs[0:2]
    evaluated = n1 + 1
    Jm = np.empty((moving.shape[0] if none > 0 and todo > 0 else 0, J, 3), dtype=np.float32)  # first_order.py
    if Jm.shape[0]:
        jacobians(cm, moving, moves, R, t, axis, revolute, Jm)
    refined = np.zeros(N, dtype=np.bool_)  # pairs whose bounds the float64 shell test gave
    mixv = np.full(N, np.nan, dtype=np.float32)  # the network blended with the first-order estimate
    escv = np.zeros(N, dtype=np.bool_)  # ... or replaced by the escape estimate (escape.py)
    direction = np.empty(J, dtype=np.float32)
    # eq. 4 picks the smallest or the largest value, and an escape-decided value is the escape's own:
    # keep the directions of the escaped pairs of smallest and largest value for the gradient
    ext_v = np.array([np.inf, -np.inf], dtype=np.float32)
    ext_i = np.array([-1, -1], dtype=np.int64)
    ext_dir = np.empty((2, J), dtype=np.float32)
    for r in range(1, n1 + 1):
        i = rows[r]
        mixv[i], escv[i] = _escaped(q, pts[i], _mix(pts[i], rawv[i], cm, Jm, radius_m, blend), ub[i], kin, radius_m, moves, esc, direction)
        if escv[i]:
            _keep_extremes(i, mixv[i], direction, ext_v, ext_i, ext_dir)
    vals = np.full(N, np.inf, dtype=np.float32)
    for i in range(N):
        if cls[i] == 1:
            vals[i] = d_s
        elif cls[i] == 2:  # d_c = -cap; eq. 3 gives max(d_s, -cap) = d_s when d_s < 0
            vals[i] = d_s if d_s < 0 else neg_cap
        elif chosen[i]:
            vals[i] = _rule(d_s, mixv[i], lb[i], ub[i], margin, neg_cap)
    if staged:
        n2 = _round_two(pts, cls, chosen, key, lb, ub, vals, cm, geo, d_s, margin, rows)
        if n2 > 0:
            m2 = _rows4(n2)
            if m2 > m1:
                bufs = (bufs[0], bufs[1], np.empty((m2, W), np.float32), np.empty((L, m2, W), np.float32), np.empty((m2, W), np.float32), bufs[5])
            evaluate_rows(rows, n2, pts, fq, fv, net, bufs, False, out, rawv)
            evaluated += n2
            for r in range(n2):
                i = rows[r]
                mixv[i], escv[i] = _escaped(q, pts[i], _mix(pts[i], rawv[i], cm, Jm, radius_m, blend), ub[i], kin, radius_m, moves, esc, direction)
                if escv[i]:
                    _keep_extremes(i, mixv[i], direction, ext_v, ext_i, ext_dir)
                vals[i] = _rule(d_s, mixv[i], lb[i], ub[i], margin, neg_cap)
    for i in range(N):  # evaluated pairs in the float32 shell: decided in float64 (culling.CullingBounds.refine)
        if cls[i] == 0 and lb[i] == 0 and ub[i] == 0 and not np.isnan(mixv[i]):
            if c64.shape[0] == 0:
                c64 = np.empty((body.shape[0], 3))
                _centres64(q, kin, exact, c64)
            if c64m.shape[0] == 0:
                c64m = _moving_rows(c64, moving, dim)
            lb[i], _, ub[i], _ = _bounds(pts[i], c64m, radius_m, inv_lip, 0.0)
            refined[i] = True
            vals[i] = _rule(d_s, mixv[i], lb[i], ub[i], margin, neg_cap)
    dist, idx = _eq4(vals, d_s)
    if not grad:
        return dist, idx, evaluated
    if idx >= 0 and dist == neg_cap:  # a base-fixed point decides: no gradient
        g_out[:] = 0.0
    elif idx >= 0 and lb[idx] > 0 and lb[idx] > mixv[idx]:  # the lower bound decided: its gradient
        s = _bounds(pts[idx], c64m, radius_m, inv_lip, 0.0)[1] if refined[idx] else \
            _bounds(pts[idx], cm[:, :dim], radius_m, inv_lip, gap_tol)[1]
        _bound_gradient(pts[idx], cm, s, inv_lip, moving, moves, R, t, axis, revolute, g_out)
    elif idx >= 0 and ub[idx] < 0 and ub[idx] < mixv[idx]:  # the upper bound decided
        s = _bounds(pts[idx], c64m, radius_m, inv_lip, 0.0)[3] if refined[idx] else \
            _bounds(pts[idx], cm[:, :dim], radius_m, inv_lip, gap_tol)[3]
        _bound_gradient(pts[idx], cm, s, inv_lip, moving, moves, R, t, axis, revolute, g_out)
    elif idx >= 0 and escv[idx]:  # the escape estimate decided: the unit vector towards its free configuration
        if idx == ext_i[0] or idx == ext_i[1]:
            g_out[:] = ext_dir[0 if idx == ext_i[0] else 1]
        else:  # a tie in value with another escaped pair: run its search again
            escape_one(q, pts[idx], kin, radius_m, moves, esc[4], esc[5], esc[0], esc[1], esc[2], esc[3], direction)
            g_out[:] = direction
    elif idx < 0 and abs(d_s - d_s_net) > 1e-5:  # an end of the self term's interval decided (as query.py)
        end = 1 if d_s == s_hi else 0
        self_gradient(q, R, t, kin, selfb, moves, dim, ends[end], ends[2 + end], g_out)
    else:
        r = -1
        for k in range(kept.shape[0]):
            if kept[k] == idx:
                r = k
        if r < 0:  # the decider was not in the kept chunk: one more pass, for its row alone
            rows[0] = idx
            evaluate_rows(rows, 1, pts, fq, fv, net, bufs, True, out, rawv)
            r = 0
        qn = enc_q.reshape(J, -1)[:, 0].copy()
        row_gradient(bufs[0], bufs[1], r, qn, freqs, half_q, Wq_t, Wts, w_head, code, residual, g_out)
        if idx >= 0 and none > 0:  # the blend: w grad e + (1 - w) grad d_hat + (e - d_hat) dw/de grad e
            e, s = estimate(pts[idx], cm[:, :dim], Jm, radius_m)
            w, dw_de, dw_dx = weight(e, depth_ratio(pts[idx], cm, s, radius_m), blend)
            if w > 0 or dw_de != 0 or dw_dx != 0:
                ge, gx = np.empty(J, dtype=np.float32), np.empty(J, dtype=np.float32)
                estimate_gradient(pts[idx], cm, Jm, s, radius_m, moving, moves, anc, R, axis, revolute, ge)
                depth_gradient(pts[idx], cm, Jm, s, radius_m, gx)
                k = e - rawv[idx]
                for j in range(J):
                    g_out[j] = w * ge[j] + (1 - w) * g_out[j] + k * (dw_de * ge[j] + dw_dx * gx[j])
    return dist, idx, evaluated


@njit(cache=True, nogil=True)
def query_kernel(q, pts, kin, geo, selfb, qnet, net, rules, exact, dist, idx, grad, evaluated):  # pragma: no cover
    """Every configuration of ``q (B, dof)`` in turn; ``pts (1|B, N, dim)``. Releases the GIL: the
    caller runs slices of a batch on several threads (no numba threading layer, whose spinning
    OpenMP workers would compete with torch's for the same cores)."""
    for b in range(q.shape[0]):
        dist[b], idx[b], evaluated[b] = _query_one(q[b], pts[min(b, pts.shape[0] - 1)], kin, geo, selfb, qnet, net, rules, exact, grad[b])
