"""The compiled (numba) CPU query: eq. 3-4 with certified culling, one configuration per thread.

Why: on the CPU a query of a few points is dominated by per-operation dispatch, not arithmetic (the
torch engine issues ~150 operations for one point; the network itself is ~10 us). This kernel runs
the same rules (field/rules/, docs/query.md) without dispatch. ``_query_one`` is the whole query for
one configuration, in named steps:

1. ``_pose``: forward kinematics, every sphere's centre;
2. ``classify_nb`` (rules/point_classes.py): outside the workspace, colliding everywhere, or evaluated;
3. ``_first_round``: the ``FIRST_ROUND`` points of smallest per-link bound (under a truncation, only
   those whose per-sphere bound is within ``max_distance + margin``; every point without
   culling) and their per-sphere bounds (rules/culling.py);
4. the network on the self term's virtual point and those points (network.py), then ``_self_term``:
   the network's self term clamped into its certified interval (rules/self_bounds.py);
5. ``_estimate_rows``: the first-order blend and the escape estimate where they apply
   (rules/first_order.py, rules/escape.py); ``_first_values``: each point's value (rules/composite.py);
6. ``_evaluate_round_two``: cull the remaining points against the first round's answer (``_round_two``),
   evaluate the rest;
7. ``_shell``: pairs inside the float32 shell decided in float64;
8. eq. 4 (``eq4_nb``), the truncation (``max_distance``), then ``_gradient``: the derivative of whatever
   gave the answer.

A row's network value does not depend on the rows evaluated with it, so culled and unculled answers are
bit for bit equal. The torch engine (torch_engine.py) serves every other device; tests check both agree.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from ...robots._fk_kernels import centre, fk_of, jacobians
from ..network import CHUNK, NetBuffers, encode, evaluate_rows, row_gradient
from ..rules.composite import FAR, SELF, eq4_nb, rule_nb
from ..rules.culling import (
    bound_nb,
    centres64_nb,
    fine_gradient_nb,
    fine_nb,
    group_speeds_nb,
    link_centres_nb,
    lower_gradient_nb,
    moving_rows_nb,
    speeds_nb,
)
from ..rules.escape import escape_one, escaped, keep_extremes
from ..rules.first_order import depth_gradient, depth_ratio, estimate_gradient_nb, estimate_nb, mix_nb, weight_nb
from ..rules.point_classes import EVALUATE, EVERYWHERE, OUTSIDE, classify_nb
from ..rules.self_bounds import BOX, CLAMPED, FACE, NONE, clip_free_nb, gradient_nb, interval_nb


class FieldArrays(NamedTuple):
    """Everything the kernel reads of a field, packed once (engines/compiled.py): the float32 and
    float64 ``KinematicArrays``, ``CullingArrays``, ``PointClassArrays``, ``SelfArrays``, ``NetArrays``."""

    kin: tuple
    kin64: tuple
    culling: tuple
    classes: tuple
    self_bounds: tuple
    net: tuple


class QueryRules(NamedTuple):
    """Per call: the culling ``margin`` (rad), ``cap``, whether to ``cull``, the first round's size,
    whether to compute the gradient, the truncation ``max_distance`` (rad; inf: none) and whether the
    self term takes part (``with_self``; without it eq. 4 runs over the points alone)."""

    margin: float
    cap: float
    cull: bool
    first: int
    grad: bool
    max_distance: float
    with_self: bool


class Pose(NamedTuple):
    """One configuration's joint frames ``R (J, 3, 3)``, ``t (J, 3)``, every sphere's centre ``call (S,
    3)``, the moving spheres' ``cm (S_m, 3)`` and their speed bounds ``speed (S_m, 2)`` (rules/culling.py)."""

    R: np.ndarray
    t: np.ndarray
    call: np.ndarray
    cm: np.ndarray
    speed: np.ndarray


class PairState(NamedTuple):
    """Per point of the cloud: its class, per-sphere bounds ``lb, ub`` (NaN: not computed), the network's
    value ``raw``, after the blend or escape ``mixed`` (``escaped``: the escape gave it), ``refined``: the
    float64 shell gave its bounds, ``chosen``: in the first round, and its value ``vals`` (inf: culled)."""

    cls: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    raw: np.ndarray
    mixed: np.ndarray
    escaped: np.ndarray
    refined: np.ndarray
    chosen: np.ndarray
    vals: np.ndarray


class Extremes(NamedTuple):
    """Eq. 4 takes the smallest or the largest value, and an escape-decided value is the escape's own:
    the escaped pairs of smallest (slot 0) and largest (slot 1) value and their directions."""

    v: np.ndarray
    i: np.ndarray
    direction: np.ndarray


class SelfTerm(NamedTuple):
    """The clamped self term ``value``, the network's own ``network``, the interval ``lo, hi`` and how its
    ends were given (``ends``: kind_lo, kind_hi, arg_lo, arg_hi; rules/self_bounds.py)."""

    value: np.float32
    network: np.float32
    lo: np.float32
    hi: np.float32
    ends: np.ndarray


@njit(cache=True, inline="always")
def _rows4(n):  # pragma: no cover
    """Rows of a buffer for ``n`` rows evaluated CHUNK at a time, padded to four."""
    m = min(n, CHUNK)
    return max(4, m + 3 - (m + 3) % 4)


@njit(cache=True, inline="always")
def _pose(q, kin, moving):  # pragma: no cover
    J = q.shape[0]
    R = np.empty((J, 3, 3), dtype=np.float32)
    t = np.empty((J, 3), dtype=np.float32)
    fk_of(q, kin, R, t)
    call = np.empty((kin.body.shape[0], 3), dtype=np.float32)  # every sphere's centre (the self term's pairs)
    for k in range(kin.body.shape[0]):
        centre(R, t, kin.body, kin.local, k, call[k])
    cm = np.empty((moving.shape[0], 3), dtype=np.float32)
    for k in range(moving.shape[0]):
        cm[k] = call[moving[k]]
    speed = np.empty((moving.shape[0], 2), dtype=np.float32)
    speeds_nb(cm, moving, kin, R, t, speed)
    return Pose(R, t, call, cm, speed)


@njit(cache=True, inline="always")
def _q_features(q, net):  # pragma: no cover
    """The encoded q and its part of the first layer ``fq (W,)``."""
    enc_q = np.empty(net.Wq_t.shape[0], dtype=np.float32)
    encode(q, net.centre_q, net.half_q, net.freqs, enc_q)
    W = net.Wq_t.shape[1]
    fq = np.zeros(W, dtype=np.float32)
    for e in range(enc_q.shape[0]):
        for j in range(W):
            fq[j] += enc_q[e] * net.Wq_t[e, j]
    return enc_q, fq


@njit(cache=True)
def _smallest(key, cls, first, sel):  # pragma: no cover
    """Indices of the ``first`` smallest keys among evaluated points (insertion into a sorted buffer)."""
    vals = np.full(first, np.inf, dtype=np.float32)
    n = 0
    for i in range(key.shape[0]):
        if cls[i] != EVALUATE:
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


@njit(cache=True, inline="always")
def _first_round(pts, st, todo, pose, cull, rules, rows, key):  # pragma: no cover
    """Fill ``rows[1:]`` with the first round's points; their per-sphere bounds into ``st``. Returns
    their number and whether culling is staged (then ``key`` holds every point's per-link bound)."""
    N, dim = pts.shape[0], pts.shape[1]
    staged = rules.cull and todo > rules.first
    if staged:
        G = cull.group_radius.shape[0]
        gc = link_centres_nb(pose.cm, cull.group_of, G)
        g_speed = group_speeds_nb(pose.speed, cull.group_of, G)
        for i in range(N):
            if st.cls[i] == EVALUATE:
                key[i] = bound_nb(
                    pts[i], gc[:, :dim], cull.group_radius, cull.group_inv_lip, g_speed, cull.group_growth, cull.gap_tol
                )[0]
        n1 = _smallest(key, st.cls, rules.first, rows[1:])
    else:
        n1 = 0
        for i in range(N):
            if st.cls[i] == EVALUATE:
                n1 += 1
                rows[n1] = i
    # under a truncation, a point whose per-sphere bound passes max_distance + margin is skipped by
    # round two whatever the first round finds: it is left out of the first round too (round two
    # meets it again and skips it)
    lim = rules.max_distance + rules.margin if staged else np.inf
    k = 0
    for r in range(1, n1 + 1):
        i = rows[r]
        st.lb[i], _, st.ub[i], _ = fine_nb(
            pts[i], pose.cm[:, :dim], cull.radius, cull.inv_lip, pose.speed, cull.growth, cull.gap_tol
        )
        if st.lb[i] <= lim:
            k += 1
            rows[k] = i
            st.chosen[i] = True
    return k, staged


@njit(cache=True, inline="always")
def _self_term(q, pose, arrays, d_s_net, dim, cap, gap_tol):  # pragma: no cover
    """The network's self term clamped into its certified interval; a pair within GAP_TOL of touching is
    decided in float64, no tolerance. Returns the ``SelfTerm`` and the float64 centres if computed."""
    kin, selfb = arrays.kin, arrays.self_bounds
    ends = np.zeros(4, dtype=np.int64)
    s_lo, s_hi = interval_nb(q, pose.call, selfb, dim, cap, gap_tol, ends)
    # lower end none, upper end a face: a pair lies within GAP_TOL of touching (the float32 shell)
    c64 = np.empty((kin.body.shape[0] if ends[0] == NONE and ends[1] == FACE else 0, 3))
    if c64.shape[0]:
        centres64_nb(q, arrays.kin64, c64)
        lo64, hi64 = interval_nb(q, c64, selfb, dim, cap, 0.0, ends)
        s_lo, s_hi = np.float32(lo64), np.float32(hi64)
    if ends[1] == BOX and clip_free_nb(q, kin, selfb, dim, gap_tol):  # outside the limits, clip(q) free: exact
        s_lo, ends[0], ends[2] = s_hi, BOX, 0
    d_s = min(max(d_s_net, s_lo), s_hi)  # certified: the true self term lies inside
    return SelfTerm(d_s, d_s_net, s_lo, s_hi, ends), c64


@njit(cache=True, inline="always")
def _estimate_rows(q, pts, rows, r0, r1, st, pose, Jm, arrays, blend, esc, ext, direction):  # pragma: no cover
    """For the points ``rows[r0:r1]``: the network's value blended (first order) or replaced by the
    escape estimate, with the escaped extremes kept for the gradient."""
    cull = arrays.culling
    for r in range(r0, r1):
        i = rows[r]
        m = mix_nb(pts[i], st.raw[i], pose.cm, Jm, cull.radius, blend)
        st.mixed[i], st.escaped[i] = escaped(
            q, pts[i], m, st.ub[i], arrays.kin, cull.moving, cull.radius, esc, direction
        )
        if st.escaped[i]:
            keep_extremes(i, st.mixed[i], direction, ext.v, ext.i, ext.direction)


@njit(cache=True, inline="always")
def _first_values(st, d_s, margin, neg_cap):  # pragma: no cover
    """Values of the points decided so far: outside (the self term), colliding everywhere (``d_c = -cap``;
    eq. 3 gives ``max(d_s, -cap) = d_s`` when ``d_s < 0``) and the first round's."""
    for i in range(st.vals.shape[0]):
        if st.cls[i] == OUTSIDE:
            st.vals[i] = d_s
        elif st.cls[i] == EVERYWHERE:
            st.vals[i] = d_s if d_s < 0 else neg_cap
        elif st.chosen[i]:
            st.vals[i] = rule_nb(d_s, st.mixed[i], st.lb[i], st.ub[i], margin, neg_cap)


@njit(cache=True, inline="always")
def _round_two(pts, st, key, pose, cull, d_s, margin, max_distance, rows):  # pragma: no cover
    """After the first round: settle or select every other evaluated point. Skipped: coarse or fine
    ``LB > min(max(u, 0), max_distance) + margin`` (then d_c > 0 and the value >= min(d_s, LB) > u, or
    the truncation's bound: rules/composite.py); the composite rule settles ``LB > d_s + margin``
    without the network. Returns how many points ``rows`` holds for it."""
    dim, vals = pts.shape[1], st.vals
    u = np.float32(np.inf)
    for i in range(pts.shape[0]):
        u = min(u, vals[i])
    thr = min(max(min(d_s, u), np.float32(0.0)), max_distance) + margin
    neg = d_s < 0  # self-collision: eq. 4 may take the max branch, nothing is skipped
    n = 0
    for i in range(pts.shape[0]):
        if st.cls[i] != EVALUATE or st.chosen[i]:
            continue
        c = key[i]  # the per-link bound, <= the per-sphere one
        if c > 0 and c > d_s + margin:
            vals[i] = d_s
            continue
        if not (c <= thr or neg):
            continue
        st.lb[i], _, st.ub[i], _ = fine_nb(
            pts[i], pose.cm[:, :dim], cull.radius, cull.inv_lip, pose.speed, cull.growth, cull.gap_tol
        )
        if st.lb[i] > 0 and st.lb[i] > d_s + margin:
            vals[i] = d_s
        elif st.lb[i] <= thr or neg:
            rows[n] = i
            n += 1
    return n


@njit(cache=True, inline="always")
def _evaluate_round_two(
    q, pts, st, key, pose, Jm, arrays, rules, blend, esc, ext, direction, d_s, neg_cap, rows, fq, bufs, out
):  # pragma: no cover
    """``_round_two``, then the network, the blend or escape and the values of the rows it selected
    (marked ``chosen``: a later round two passes over them). Returns their number and the buffers
    (grown if they were too small)."""
    net = arrays.net
    n2 = _round_two(pts, st, key, pose, arrays.culling, d_s, rules.margin, rules.max_distance, rows)
    if n2 > 0:
        m2 = _rows4(n2)
        if m2 > bufs.Z0s.shape[0]:
            W, L = net.Wq_t.shape[1], net.Ws.shape[0]
            bufs = NetBuffers(
                bufs.Z0k,
                bufs.Zkk,
                np.empty((m2, W), np.float32),
                np.empty((L, m2, W), np.float32),
                np.empty((m2, W), np.float32),
                bufs.enc_p,
            )
        evaluate_rows(rows, n2, pts, fq, net, bufs, False, out, st.raw)
        _estimate_rows(q, pts, rows, 0, n2, st, pose, Jm, arrays, blend, esc, ext, direction)
        for r in range(n2):
            i = rows[r]
            st.vals[i] = rule_nb(d_s, st.mixed[i], st.lb[i], st.ub[i], rules.margin, neg_cap)
            st.chosen[i] = True
    return n2, bufs


@njit(cache=True, inline="always")
def _shell(q, pts, st, arrays, c64, speed, d_s, margin, neg_cap):  # pragma: no cover
    """Evaluated pairs in the float32 shell (``LB = UB = 0``): bounds in float64 at the float32 inputs,
    no tolerance (``CullingBounds.refine``). Returns the moving spheres' float64 centres (empty if none
    was needed)."""
    cull, dim = arrays.culling, pts.shape[1]
    c64m = np.empty((0, dim))
    for i in range(pts.shape[0]):
        if st.cls[i] == EVALUATE and st.lb[i] == 0 and st.ub[i] == 0 and not np.isnan(st.mixed[i]):
            if c64.shape[0] == 0:
                c64 = np.empty((arrays.kin.body.shape[0], 3))
                centres64_nb(q, arrays.kin64, c64)
            if c64m.shape[0] == 0:
                c64m = moving_rows_nb(c64, cull.moving, dim)
            st.lb[i], _, st.ub[i], _ = fine_nb(pts[i], c64m, cull.radius, cull.inv_lip, speed, cull.growth, 0.0)
            st.refined[i] = True
            st.vals[i] = rule_nb(d_s, st.mixed[i], st.lb[i], st.ub[i], margin, neg_cap)
    return c64m


@njit(cache=True, inline="always")
def _bound_sphere(p, refined, c64m, pose, cull, upper):  # pragma: no cover
    """The sphere that gives the pair's LB (or UB with ``upper``), found as the bound was computed."""
    if refined:
        _, k_lb, _, k_ub = fine_nb(p, c64m, cull.radius, cull.inv_lip, pose.speed, cull.growth, 0.0)
    else:
        _, k_lb, _, k_ub = fine_nb(
            p, pose.cm[:, : p.shape[0]], cull.radius, cull.inv_lip, pose.speed, cull.growth, cull.gap_tol
        )
    return k_ub if upper else k_lb


@njit(cache=True, inline="always")
def _network_gradient(
    q, pts, idx, st, pose, Jm, arrays, blend, kept, rows, fq, enc_q, bufs, out, g_out
):  # pragma: no cover
    """The network's gradient at the deciding pair (from the kept pre-activations, else one more pass
    for its row alone), with the first-order blend's exact gradient where the blend moved the value."""
    net, cull, J = arrays.net, arrays.culling, q.shape[0]
    r = -1
    for k in range(kept.shape[0]):
        if kept[k] == idx:
            r = k
    if r < 0:
        rows[0] = idx
        evaluate_rows(rows, 1, pts, fq, net, bufs, True, out, st.raw)
        r = 0
    qn = enc_q.reshape(J, -1)[:, 0].copy()
    row_gradient(bufs.Z0k, bufs.Zkk, r, qn, net, g_out)
    if idx < 0 or blend.none <= 0:
        return
    # the blend: w grad e + (1 - w) grad d_hat + (e - d_hat) dw/de grad e (rules/first_order.py)
    p, cm, radius = pts[idx], pose.cm, cull.radius
    e, s = estimate_nb(p, cm[:, : p.shape[0]], Jm, radius)
    w, dw_de, dw_dx = weight_nb(e, depth_ratio(p, cm, s, radius), blend)
    if w > 0 or dw_de != 0 or dw_dx != 0:
        ge, gx = np.empty(J, dtype=np.float32), np.empty(J, dtype=np.float32)
        estimate_gradient_nb(p, cm, Jm, s, radius, cull.moving, arrays.kin, pose.R, ge)
        depth_gradient(p, cm, Jm, s, radius, gx)
        k = e - st.raw[idx]
        for j in range(J):
            g_out[j] = w * ge[j] + (1 - w) * g_out[j] + k * (dw_de * ge[j] + dw_dx * gx[j])


@njit(cache=True, inline="always")
def _gradient(
    q, pts, dist, idx, st, sterm, pose, Jm, c64m, arrays, blend, esc, ext, neg_cap, net_state, g_out
):  # pragma: no cover
    """``g_out`` := the derivative of whatever gave the answer ``(dist, idx)``."""
    cull = arrays.culling
    if idx >= 0 and dist == neg_cap:  # a point colliding everywhere decides: no gradient
        g_out[:] = 0.0
    elif idx >= 0 and st.lb[idx] > 0 and st.lb[idx] > st.mixed[idx]:  # the lower bound decided
        s = _bound_sphere(pts[idx], st.refined[idx], c64m, pose, cull, False)
        tol = np.float32(0.0) if st.refined[idx] else cull.gap_tol
        lower_gradient_nb(
            pts[idx],
            pose.cm,
            s,
            cull.radius,
            cull.inv_lip,
            pose.speed,
            cull.growth,
            tol,
            cull.moving,
            arrays.kin,
            pose.R,
            pose.t,
            g_out,
        )
    elif idx >= 0 and st.ub[idx] < 0 and st.ub[idx] < st.mixed[idx]:  # the upper bound decided
        s = _bound_sphere(pts[idx], st.refined[idx], c64m, pose, cull, True)
        fine_gradient_nb(pts[idx], pose.cm, s, cull.inv_lip, cull.moving, arrays.kin, pose.R, pose.t, g_out)
    elif idx >= 0 and st.escaped[idx]:  # the escape estimate decided: the unit vector towards its free configuration
        if idx == ext.i[0] or idx == ext.i[1]:
            g_out[:] = ext.direction[0 if idx == ext.i[0] else 1]
        else:  # a tie in value with another escaped pair: run its search again
            direction = np.empty(q.shape[0], dtype=np.float32)
            escape_one(q, pts[idx], arrays.kin, cull.moving, cull.radius, esc, direction)
            g_out[:] = direction
    elif idx == SELF and abs(sterm.value - sterm.network) > CLAMPED:  # an end of the self term's interval decided
        end = 1 if sterm.value == sterm.hi else 0
        gradient_nb(
            q, pose.R, pose.t, arrays.kin, arrays.self_bounds, pts.shape[1], sterm.ends[end], sterm.ends[2 + end], g_out
        )
    else:
        kept, rows, fq, enc_q, bufs, out = net_state
        _network_gradient(q, pts, idx, st, pose, Jm, arrays, blend, kept, rows, fq, enc_q, bufs, out, g_out)


@njit(cache=True)
def _query_one(q, pts, arrays, rules, blend, esc, g_out):  # pragma: no cover
    """One configuration: ``(distance, index, network rows)``; the gradient into ``g_out``."""
    kin, cull, net = arrays.kin, arrays.culling, arrays.net
    neg_cap = np.float32(-rules.cap)  # float32, as stored: the everywhere test in _gradient compares equal
    J, N, W, dim = q.shape[0], pts.shape[0], net.Wq_t.shape[1], pts.shape[1]
    pose = _pose(q, kin, cull.moving)
    enc_q, fq = _q_features(q, net)
    st = PairState(
        np.empty(N, dtype=np.int8),
        np.full(N, np.nan, dtype=np.float32),
        np.full(N, np.nan, dtype=np.float32),
        np.full(N, np.nan, dtype=np.float32),
        np.full(N, np.nan, dtype=np.float32),
        np.zeros(N, dtype=np.bool_),
        np.zeros(N, dtype=np.bool_),
        np.zeros(N, dtype=np.bool_),
        np.full(N, np.inf, dtype=np.float32),
    )
    todo = classify_nb(pts, arrays.classes, st.cls)
    rows = np.empty(max(todo, rules.first) + 1, dtype=np.int64)
    rows[0] = -1  # round 1: the self term's virtual point, then the points of smallest bound
    key = np.empty(N if rules.cull and todo > rules.first else 0, dtype=np.float32)
    n1, staged = _first_round(pts, st, todo, pose, cull, rules, rows, key)
    L, m1 = net.Ws.shape[0], _rows4(n1 + 1)  # buffers no larger than needed: allocation shows in small queries
    bufs = NetBuffers(
        np.empty((m1, W), np.float32),
        np.empty((L, m1, W), np.float32),
        np.empty((m1, W), np.float32),
        np.empty((L, m1, W), np.float32),
        np.empty((m1, W), np.float32),
        np.empty(net.Wp_t.shape[0], np.float32),
    )
    out = np.empty(CHUNK, np.float32)
    d_s_net = evaluate_rows(rows, n1 + 1, pts, fq, net, bufs, True, out, st.raw)
    sterm, c64 = _self_term(q, pose, arrays, d_s_net, dim, rules.cap, cull.gap_tol)
    # without the self term every rule sees d_s = +inf: eq. 3 gives d_c, nothing is settled as d_s
    d_s = sterm.value if rules.with_self else np.float32(np.inf)
    kept = rows[: min(CHUNK, n1 + 1)].copy()  # the points whose pre-activations stay in the keep buffers
    evaluated = n1 + 1
    Jm = np.empty(
        (cull.moving.shape[0] if blend.none > 0 and todo > 0 else 0, J, 3), dtype=np.float32
    )  # rules/first_order.py
    if Jm.shape[0]:
        jacobians(pose.cm, cull.moving, kin.moves, pose.R, pose.t, kin.axis, kin.revolute, Jm)
    ext = Extremes(
        np.array([np.inf, -np.inf], dtype=np.float32),
        np.array([-1, -1], dtype=np.int64),
        np.empty((2, J), dtype=np.float32),
    )
    direction = np.empty(J, dtype=np.float32)
    _estimate_rows(q, pts, rows, 1, n1 + 1, st, pose, Jm, arrays, blend, esc, ext, direction)
    _first_values(st, d_s, rules.margin, neg_cap)
    if staged:
        n2, bufs = _evaluate_round_two(
            q, pts, st, key, pose, Jm, arrays, rules, blend, esc, ext, direction, d_s, neg_cap, rows, fq, bufs, out
        )
        evaluated += n2
    c64m = _shell(q, pts, st, arrays, c64, pose.speed, d_s, rules.margin, neg_cap)
    dist, idx = eq4_nb(st.vals, d_s)
    if (
        dist >= rules.max_distance or dist == np.inf
    ):  # certified >= max_distance; inf: no point can be met (rules/composite.py)
        g_out[:] = 0.0
        return np.float32(rules.max_distance if rules.max_distance < np.inf else rules.cap), FAR, evaluated
    if rules.grad:
        _gradient(
            q,
            pts,
            dist,
            idx,
            st,
            sterm,
            pose,
            Jm,
            c64m,
            arrays,
            blend,
            esc,
            ext,
            neg_cap,
            (kept, rows, fq, enc_q, bufs, out),
            g_out,
        )
    return dist, idx, evaluated


@njit(cache=True, nogil=True)
def query_kernel(q, pts, arrays, rules, blend, esc, dist, idx, grad, evaluated):  # pragma: no cover
    """Every configuration of ``q (B, dof)`` in turn; ``pts (1|B, N, dim)``. Releases the GIL: the
    caller runs slices of a batch on several threads (no numba threading layer, whose spinning
    OpenMP workers would compete with torch's for the same cores)."""
    for b in range(q.shape[0]):
        dist[b], idx[b], evaluated[b] = _query_one(
            q[b], pts[min(b, pts.shape[0] - 1)], arrays, rules, blend, esc, grad[b]
        )
