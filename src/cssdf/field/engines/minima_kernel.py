"""Separated minima of a cloud in one compiled pass (``DistanceField.minima``, field/minima.py).

The j-th minimum of configuration b is the deciding point of the cloud alone (no self term, truncated
at ``max_distance``) once every point within the separation of ``away[b]`` and of the minima already
taken is left out. Asked as ``count`` separate queries of masked clouds, each query evaluates nearly the
same network rows again (measured on the Panda MPC's rows, control/barrier.py: ~170 rows a query, 3
queries, over ~400 candidate points). Here every row is evaluated at most once per configuration:

1. the query's first round (kernel.py ``_first_round``) over the points not left out;
2. per minimum: round two (``_evaluate_round_two``) against the smallest value known among the points not left
   out, then the float32 shell (``_shell``), then the smallest value among those points (ties to the
   lower index) and the derivative of what gave it (``_gradient``); then the points within the
   separation of it are left out.

Why the answer is the masked query's, bit for bit: a row's value does not depend on the rows evaluated
with it, and any point round two skips has ``LB > min(max(u, 0), max_distance) + margin`` with ``u`` a
value some point not left out has, so its value (``>= LB``) can neither be the minimum nor make it
negative -- the masked query's own culling argument, for a ``u`` that only comes sooner. Tested against
the masked queries (tests/field/test_minima.py), which are also this kernel's twin on other devices.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ...robots._fk_kernels import jacobians
from ..network import CHUNK, NetBuffers, evaluate_rows
from ..rules.composite import FAR
from ..rules.point_classes import EVALUATE, EVERYWHERE, classify_nb
from .kernel import (
    Extremes,
    PairState,
    SelfTerm,
    _estimate_rows,
    _evaluate_round_two,
    _first_round,
    _first_values,
    _gradient,
    _pose,
    _q_features,
    _rows4,
    _shell,
)

LEFT_OUT = (
    3  # a point class beside point_classes' EVALUATE / OUTSIDE / EVERYWHERE: within the separation of a taken point
)


@njit(cache=True, inline="always")
def _leave_out(pts, centre, sep2, st):  # pragma: no cover
    """Every point that could decide within ``sqrt(sep2)`` (m) of ``centre`` is left out (float64 distances)."""
    for i in range(pts.shape[0]):
        if st.cls[i] == EVALUATE or st.cls[i] == EVERYWHERE:
            s = 0.0
            for c in range(pts.shape[1]):
                d = np.float64(pts[i, c]) - np.float64(centre[c])
                s += d * d
            if s < sep2:
                st.cls[i] = LEFT_OUT
                st.vals[i] = np.inf


@njit(cache=True, inline="always")
def _smallest_value(vals):  # pragma: no cover
    """The smallest value and its index (ties to the lower index; -1 when none is finite)."""
    v, k = np.float32(np.inf), -1
    for i in range(vals.shape[0]):
        if vals[i] < v:
            v, k = vals[i], i
    return v, k


@njit(cache=True)
def _minima_one(q, pts, away, sep2, count, arrays, rules, blend, esc, dist, idx, grad):  # pragma: no cover
    """One configuration's ``count`` minima into ``dist, idx (count,)``, ``grad (count, dof)``; returns
    the network rows spent."""
    kin, cull, net = arrays.kin, arrays.culling, arrays.net
    neg_cap = np.float32(-rules.cap)
    d_s = np.float32(np.inf)  # the points alone: eq. 3 gives d_c (kernel.py, with_self False)
    J, N, W, dim = q.shape[0], pts.shape[0], net.Wq_t.shape[1], pts.shape[1]
    tau = np.float32(rules.max_distance)
    dist[:] = tau
    idx[:] = FAR
    grad[:] = 0.0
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
    classify_nb(pts, arrays.classes, st.cls)
    _leave_out(pts, away, sep2, st)
    todo = 0
    for i in range(N):
        todo += st.cls[i] == EVALUATE
    rows = np.empty(max(todo, rules.first) + 1, dtype=np.int64)
    key = np.empty(N if rules.cull and todo > rules.first else 0, dtype=np.float32)
    n1, staged = _first_round(pts, st, todo, pose, cull, rules, rows, key)
    L, m1 = net.Ws.shape[0], _rows4(max(n1, 1))
    bufs = NetBuffers(
        np.empty((m1, W), np.float32),
        np.empty((L, m1, W), np.float32),
        np.empty((m1, W), np.float32),
        np.empty((L, m1, W), np.float32),
        np.empty((m1, W), np.float32),
        np.empty(net.Wp_t.shape[0], np.float32),
    )
    out = np.empty(CHUNK, np.float32)
    first = rows[1 : n1 + 1]  # no virtual point: the self term takes no part
    evaluate_rows(first, n1, pts, fq, net, bufs, True, out, st.raw)
    kept = first[: min(CHUNK, n1)].copy()  # their pre-activations stay in the keep buffers (the gradient reads them)
    evaluated = n1
    Jm = np.empty((cull.moving.shape[0] if blend.none > 0 and todo > 0 else 0, J, 3), dtype=np.float32)
    if Jm.shape[0]:
        jacobians(pose.cm, cull.moving, kin.moves, pose.R, pose.t, kin.axis, kin.revolute, Jm)
    ext = Extremes(
        np.array([np.inf, -np.inf], dtype=np.float32),
        np.array([-1, -1], dtype=np.int64),
        np.empty((2, J), dtype=np.float32),
    )
    direction = np.empty(J, dtype=np.float32)
    _estimate_rows(q, pts, first, 0, n1, st, pose, Jm, arrays, blend, esc, ext, direction)
    _first_values(st, d_s, rules.margin, neg_cap)  # the chosen rows' values; the left-out points stay at inf
    sterm = SelfTerm(
        d_s, d_s, np.float32(-np.inf), d_s, np.zeros(4, dtype=np.int64)
    )  # never read: no point is the self term
    scratch = np.full(1, -3, dtype=np.int64)  # _network_gradient's row buffer: it writes the row it evaluates again
    c64m = np.empty((0, dim))
    for j in range(count):
        if staged:  # evaluated rows are marked chosen: round two passes over them from now on
            n2, bufs = _evaluate_round_two(
                q, pts, st, key, pose, Jm, arrays, rules, blend, esc, ext, direction, d_s, neg_cap, rows, fq, bufs, out
            )
            evaluated += n2
        shell64 = _shell(q, pts, st, arrays, np.empty((0, 3)), pose.speed, d_s, rules.margin, neg_cap)
        if shell64.shape[0]:
            c64m = shell64
        v, k = _smallest_value(st.vals)
        if (
            k < 0 or v >= rules.max_distance
        ):  # nothing left within the truncation: this minimum and the later ones are FAR
            break
        dist[j], idx[j] = v, k
        if rules.grad:
            _gradient(
                q,
                pts,
                v,
                k,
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
                (kept, scratch, fq, enc_q, bufs, out),
                grad[j],
            )
            if scratch[0] == k:  # its row was evaluated again into the keep buffers: what they held is gone
                kept[:] = -3
            scratch[0] = -3
        _leave_out(pts, pts[k], sep2, st)
    return evaluated


@njit(cache=True, nogil=True)
def minima_kernel(q, pts, away, sep2, count, arrays, rules, blend, esc, dist, idx, grad, evaluated):  # pragma: no cover
    """Every configuration of ``q (B, dof)`` in turn; ``pts (1|B, N, dim)``, ``away (B, dim)``; outputs
    ``dist, idx (B, count)``, ``grad (B, count, dof)``, ``evaluated (B,)``. Releases the GIL."""
    for b in range(q.shape[0]):
        evaluated[b] = _minima_one(
            q[b],
            pts[min(b, pts.shape[0] - 1)],
            away[b],
            sep2,
            count,
            arrays,
            rules,
            blend,
            esc,
            dist[b],
            idx[b],
            grad[b],
        )
