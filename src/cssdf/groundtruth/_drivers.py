"""Batched oracle drivers (numba, parallel over samples): d_c, d_s and their composite (eq. 3).

Status codes per sample: 0 ok, 1 decided by a joint limit, 2 point unreachable (d_c = +cap), 3 point
inside a sphere fixed to the base or inside a root-link sphere for every root-joint angle (always
colliding, d_c = -cap), 4 no projection converged; the
composite also reports 5 + (the self term's status) where d_s decided but no contact with p was found
(the oracle then searches the point term below d_s with a wider ball). Status 4 inside a collision
(``FAILED``, no free configuration verified) comes with ``-cap`` in the kernels; ``oracle.py`` turns
it into NaN, so ``-cap`` as a label only ever means status 3: no free configuration exists.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from ._kernels import TOL, _h, centre, contact_value, fk_of, free, norm_diff, polish, start_from, touch

TOP = 3  # coarse contacts that get polished
BALL_TOP = 16  # candidates whose nearest ball sample starts an extra projection (point term)
SELF_BALL_TOP = 4  # the same for the self term (measured: more found nothing nearer, docs/groundtruth.md)
BALL_MAX = 3.0  # rad: ball radius when nothing was found yet
BALL_MIN = 64  # fewest ball draws, however small the ball
# status codes (module doc); one definition, read by oracle.py
OK, LIMIT, UNREACHABLE, EVERYWHERE = 0, 1, 2, 3
FAILED = 4  # no projection converged (inside a collision: no free configuration verified)
SELF_DECIDED = 5  # + the self term's status: d_s decided, no contact with p found below it
POLISH_ITERS = (
    60  # descent steps of polish(), independent of the projection iterations (polish runs on TOP contacts only: cheap)
)


INWARD_STEPS = np.array([0.1, 0.3])  # rad: extra starts inside the limits for a q on or outside them
# rad: when no other start verifies, starts q0 +- step along each joint in turn. A projection started
# at a symmetric configuration (planar2 folded flat: every pair gradient vanishes or flips) cannot
# move; one joint's offset breaks the symmetry. Only failed searches pay for them (2 * dof * 2 starts).
FALLBACK_STEPS = np.array([0.05, 0.3])


@njit(cache=True)
def _hash_start(q0, p, s, radius, hgrid, offsets, entries, Qh, Ch):  # pragma: no cover
    """The hashed configuration nearest to q0 (in C-space) whose sphere s contains p, or -1."""
    origin, dx, dims = hgrid
    v0 = int(np.floor((p[0] - origin[0]) / dx))
    v1 = int(np.floor((p[1] - origin[1]) / dx))
    v2 = int(np.floor((p[2] - origin[2]) / dx))
    if v0 < 0 or v1 < 0 or v2 < 0 or v0 >= dims[0] or v1 >= dims[1] or v2 >= dims[2]:
        return -1
    key = ((v0 * dims[1] + v1) * dims[2] + v2) * radius.shape[0] + s
    best, arg = np.inf, -1
    r2 = radius[s] * radius[s]
    for e in range(offsets[key], offsets[key + 1]):
        c = entries[e]
        d2 = (Ch[c, s, 0] - p[0]) ** 2 + (Ch[c, s, 1] - p[1]) ** 2 + (Ch[c, s, 2] - p[2]) ** 2
        if d2 >= r2:
            continue
        dq = norm_diff(Qh[c], q0)
        if dq < best:
            best, arg = dq, c
    return arg


@njit(parallel=True, cache=True)
def hash_nearest_colliding(Q0, P, radius, hash_, out):  # pragma: no cover
    """Per sample, the hashed configuration nearest to q whose sphere (any) holds p, or -1."""
    (origin, dx, dims), offsets, entries, Qh, Ch = hash_
    for m in prange(Q0.shape[0]):
        best, arg = np.inf, -1
        for s in range(radius.shape[0]):
            c = _hash_start(Q0[m], P[m], s, radius, (origin, dx, dims), offsets, entries, Qh, Ch)
            if c >= 0:
                d = norm_diff(Qh[c], Q0[m])
                if d < best:
                    best, arg = d, c
        out[m] = arg


@njit(cache=True, inline="always")
def _keep_nearer(q, q0, best, out):  # pragma: no cover
    """A verified candidate ``q``: copied to ``out`` if nearer to q0 than ``best``; the new best."""
    dist = norm_diff(q, q0)
    if dist < best:
        out[:] = q
        return dist
    return best


@njit(cache=True)
def _insert(topd, topq, tops, topo, dist, q, s, o):  # pragma: no cover
    n = topd.shape[0]
    if dist >= topd[n - 1]:
        return
    i = n - 1
    while i > 0 and topd[i - 1] > dist:
        topd[i] = topd[i - 1]
        topq[i] = topq[i - 1]
        tops[i], topo[i] = tops[i - 1], topo[i - 1]
        i -= 1
    topd[i] = dist
    topq[i] = q
    tops[i], topo[i] = s, o


@njit(cache=True)
def nearest_contact(
    q0, p, kr, cs, co, lb, lipk, threshold, pert, ball, hash_, iters, out_q, ball_top
):  # pragma: no cover
    """``min_k`` distance from q0 to the contact surface of candidate k (sphere ``cs[k]`` vs p when
    ``co[k] < 0``, else vs sphere ``co[k]``), searched in order of the lower bounds ``lb`` and pruned
    once ``lb`` reaches the best contact found. Returns the distance (``threshold`` if nothing nearer);
    ``out_q`` receives the contact configuration when one is nearer than ``threshold``."""
    hgrid, offsets, entries, Qh, Ch = hash_
    J = q0.shape[0]
    E = pert.shape[0]
    topd = np.full(TOP, np.inf)
    topq = np.empty((TOP, J))
    tops = np.empty(TOP, dtype=np.int64)
    topo = np.empty(TOP, dtype=np.int64)
    tmp = np.empty(J)
    start = np.empty(J)
    order = np.argsort(lb)
    for kk in range(order.shape[0]):
        k = order[kk]
        if lb[k] >= min(threshold, topd[0]):
            break
        s, o = cs[k], co[k]
        hs = _hash_start(q0, p, s, kr.radius, hgrid, offsets, entries, Qh, Ch) if o < 0 else -1
        for e in range(E + 2):
            if e == E + 1:
                if hs < 0:
                    continue
                start[:] = Qh[hs]
            else:
                start_from(q0, pert, e, start)
            if touch(q0, start, kr, s, o, p, iters, tmp) >= TOL:
                continue
            _insert(topd, topq, tops, topo, norm_diff(tmp, q0), tmp, s, o)
    R = np.empty((J, 3, 3))
    t = np.empty((J, 3))
    a, b, n = np.empty(3), np.empty(3), np.empty(3)
    g = np.empty(J)
    # globalisation: configurations drawn in the ball of the best radius so far; those nearest to a
    # contact (value per unit of lever) start extra projections, so other basins are found too
    radius = min(topd[0], threshold, BALL_MAX)
    # the ball's volume shrinks as radius^dof: small balls need fewer draws (all of them from 1 rad up)
    n_ball = min(ball.shape[0], max(BALL_MIN, int(ball.shape[0] * radius)))
    if n_ball > 0 and lb.shape[0] > 0 and (lb.min() < radius):
        # per candidate, the ball sample nearest to its contact; the BALL_TOP best candidates start
        # projections from their sample (one per candidate: diverse spheres / pairs, diverse basins)
        kbest = np.full(cs.shape[0], np.inf)
        karg = np.zeros(cs.shape[0], dtype=np.int64)
        qs = np.empty(J)
        for m in range(n_ball):
            for j in range(J):
                qs[j] = q0[j] + radius * ball[m, j]
            fk_of(qs, kr, R, t)
            for k in range(cs.shape[0]):
                if lb[k] >= radius:
                    continue
                v = contact_value(kr, cs[k], co[k], p, R, t, a, b) / lipk[k]
                if v < kbest[k]:
                    kbest[k], karg[k] = v, m
        order_k = np.argsort(kbest)
        for kk in range(min(ball_top, cs.shape[0])):
            k = order_k[kk]
            if kbest[k] == np.inf:
                break
            for j in range(J):
                start[j] = q0[j] + radius * ball[karg[k], j]
            if touch(q0, start, kr, cs[k], co[k], p, iters, tmp) < TOL:
                _insert(topd, topq, tops, topo, norm_diff(tmp, q0), tmp, cs[k], co[k])
    best = threshold
    for i in range(TOP):
        if topd[i] == np.inf:
            break
        q = polish(q0, topq[i], kr, tops[i], topo[i], p, POLISH_ITERS)
        if abs(_h(q, kr, tops[i], topo[i], p, R, t, a, b, n, g)) < TOL:
            best = _keep_nearer(q, q0, best, out_q)
    return best


@njit(cache=True)
def collides_everywhere(p, kr):  # pragma: no cover
    """p held by the root link's spheres at every root-joint angle (the ``sweep_*`` fields of ``kr``:
    ``everywhere.root_sweep_arrays``): each sphere holds p over an open arc of angles; covered circle."""
    origin, axis, e1, rho, z, radius, phase = (
        kr.sweep_origin,
        kr.sweep_axis,
        kr.sweep_e1,
        kr.sweep_rho,
        kr.sweep_z,
        kr.sweep_radius,
        kr.sweep_phase,
    )
    K = radius.shape[0]
    s = np.empty(2 * K)
    e = np.empty(2 * K)
    n = 0
    for k in range(K):
        v0, v1, v2 = p[0] - origin[k, 0], p[1] - origin[k, 1], p[2] - origin[k, 2]
        zp = v0 * axis[k, 0] + v1 * axis[k, 1] + v2 * axis[k, 2]
        w0, w1, w2 = v0 - zp * axis[k, 0], v1 - zp * axis[k, 1], v2 - zp * axis[k, 2]
        rho_p = np.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
        den = 2.0 * rho_p * rho[k]
        num = rho_p * rho_p + rho[k] * rho[k] + (zp - z[k]) ** 2 - radius[k] * radius[k]
        if num < -den:
            return True  # inside at every angle (the single-sphere rule of the field)
        if num >= den:
            continue  # inside at no angle
        half = np.arccos(num / den)
        f0 = axis[k, 1] * e1[k, 2] - axis[k, 2] * e1[k, 1]  # e2 = axis x e1
        f1 = axis[k, 2] * e1[k, 0] - axis[k, 0] * e1[k, 2]
        f2 = axis[k, 0] * e1[k, 1] - axis[k, 1] * e1[k, 0]
        phi_p = np.arctan2(w0 * f0 + w1 * f1 + w2 * f2, w0 * e1[k, 0] + w1 * e1[k, 1] + w2 * e1[k, 2])
        c = (phi_p - phase[k] - half) % (2.0 * np.pi)  # the arc (c, c + 2 half), and its copy one turn down
        s[n], e[n] = c, c + 2.0 * half
        s[n + 1], e[n + 1] = c - 2.0 * np.pi, c + 2.0 * half - 2.0 * np.pi
        n += 2
    order = np.argsort(s[:n])
    reach = 0.0
    for m in range(n):  # open arcs: each must start strictly before the covered stretch ends
        if s[order[m]] >= reach:
            break
        reach = max(reach, e[order[m]])
    return n > 0 and reach > 2.0 * np.pi


@njit(cache=True)
def _point_terms(q0, p, kr, lip, reach, root, R, t, c):  # pragma: no cover
    """Candidate spheres for p (those that can reach it), their h at q0, and the inside flags."""
    body, radius = kr.body, kr.radius
    S = radius.shape[0]
    fk_of(q0, kr, R, t)
    dp = np.sqrt((p[0] - root[0]) ** 2 + (p[1] - root[1]) ** 2 + (p[2] - root[2]) ** 2)
    h = np.empty(S)
    cand = np.zeros(S, dtype=np.bool_)
    inside, fixed_hit = False, False
    for s in range(S):
        centre(R, t, body, kr.local, s, c)
        h[s] = np.sqrt((c[0] - p[0]) ** 2 + (c[1] - p[1]) ** 2 + (c[2] - p[2]) ** 2) - radius[s]
        if body[s] < 0:
            fixed_hit = fixed_hit or h[s] < 0
        elif dp <= reach[s] + radius[s] + 1e-9:
            cand[s] = True
            inside = inside or h[s] < 0
    fixed_hit = fixed_hit or (inside and collides_everywhere(p, kr))
    idx = np.flatnonzero(cand)
    lb = np.empty(idx.shape[0])
    for k in range(idx.shape[0]):
        lb[k] = h[idx[k]] / lip[idx[k]]
    return idx, lb, inside, fixed_hit


@njit(cache=True)
def _self_terms(q0, kr, pairs, pair_lip, lo, hi, R, t, a, b):  # pragma: no cover
    body, local, radius = kr.body, kr.local, kr.radius
    fk_of(q0, kr, R, t)
    NP = pairs.shape[0]
    lb = np.empty(NP)
    inside = False
    for k in range(NP):
        centre(R, t, body, local, pairs[k, 0], a)
        centre(R, t, body, local, pairs[k, 1], b)
        g = (
            np.sqrt((a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2 + (a[2] - b[2]) ** 2)
            - radius[pairs[k, 0]]
            - radius[pairs[k, 1]]
        )
        inside = inside or g < 0
        lb[k] = g / pair_lip[k]
    lim, jlim, at = np.inf, 0, 0.0
    for j in range(q0.shape[0]):
        if q0[j] - lo[j] < lim:
            lim, jlim, at = q0[j] - lo[j], j, lo[j]
        if hi[j] - q0[j] < lim:
            lim, jlim, at = hi[j] - q0[j], j, hi[j]
    return lb, inside or lim < 0, lim, jlim, at


@njit(cache=True)
def _free_best(q0, p, kr, cs, co, use_limits, lo, hi, pert, iters, qb):  # pragma: no cover
    """The nearest verified-free configuration over the starts q0, q0 + perturbations and (with
    limits, q0 on or outside them) q0 clipped into the limits and moved INWARD_STEPS further in on the
    clipped joints; if none verifies, the FALLBACK_STEPS starts. Returns its distance (inf if none
    verified: the caller reports a failed search, never a distance).

    The inward starts matter where the clip is degenerate: planar2 folded exactly onto itself at
    q2 = -pi has pair gradients that flip sign there, so a projection started on it cannot cross."""
    J = q0.shape[0]
    tmp = np.empty(J)
    start = np.empty(J)
    best = np.inf
    clipped = False
    if use_limits:
        for j in range(J):
            clipped = clipped or q0[j] <= lo[j] or q0[j] >= hi[j]
    n_extra = (1 + INWARD_STEPS.shape[0]) if clipped else 0
    for e in range(pert.shape[0] + 1 + n_extra):
        k = e - pert.shape[0] - 1  # >= 0: the clip (k = 0) and its inward moves
        if k >= 0:
            step = INWARD_STEPS[k - 1] if k > 0 else 0.0
            for j in range(J):
                c = min(max(q0[j], lo[j]), hi[j])
                if q0[j] <= lo[j]:
                    c = min(lo[j] + step, hi[j])
                elif q0[j] >= hi[j]:
                    c = max(hi[j] - step, lo[j])
                start[j] = c
        else:
            start_from(q0, pert, e, start)
        if free(q0, start, kr, cs, co, p, use_limits, lo, hi, iters, tmp) >= -1e-6:
            best = _keep_nearer(tmp, q0, best, qb)
    if best < np.inf:
        return best
    for e in range(2 * J * FALLBACK_STEPS.shape[0]):
        j, rest = e % J, e // J
        start[:] = q0
        start[j] += FALLBACK_STEPS[rest // 2] * (1.0 if rest % 2 == 0 else -1.0)
        if use_limits:
            start[j] = min(max(start[j], lo[j]), hi[j])
        if free(q0, start, kr, cs, co, p, use_limits, lo, hi, iters, tmp) >= -1e-6:
            best = _keep_nearer(tmp, q0, best, qb)
    return best


# Inside self-collision the free projection's starts sit near q0, and the nearest free configuration
# can lie in another direction (a limit face and a pair contact pulling apart: one of 40 Panda face
# configurations came out 16 % too deep). Configurations drawn in the ball of the best radius that are
# already free are witnesses themselves, and the nearest few start projections. The draws are fixed
# (deterministic labels); a robot of dof J uses the first J columns, normalised: uniform in its ball.
# Only for q0 within the limits (faces included): outside them the clip and its inward moves start the
# search, and the ball there cost a quarter of the labelling time (bench data: 1247 vs 1706 samples/s).
INSIDE_BALL = 512  # draws at a best radius of 1 rad and more; fewer in smaller balls (at least BALL_MIN)
INSIDE_BALL_STARTS = 4
_BALL_DIR = np.random.default_rng(20261215).standard_normal((INSIDE_BALL, 16))
_BALL_RAD = np.random.default_rng(20261216).random(INSIDE_BALL)


@njit(cache=True)
def _self_free(q, kr, pairs, R, t, c):  # pragma: no cover
    """``q`` (inside the limits) has no overlapping pair: every centre once, the first overlap stops."""
    body, local, radius = kr.body, kr.local, kr.radius
    fk_of(q, kr, R, t)
    for s in range(radius.shape[0]):
        centre(R, t, body, local, s, c[s])
    for k in range(pairs.shape[0]):
        i, j = pairs[k, 0], pairs[k, 1]
        rr = radius[i] + radius[j]
        if (c[i, 0] - c[j, 0]) ** 2 + (c[i, 1] - c[j, 1]) ** 2 + (c[i, 2] - c[j, 2]) ** 2 < rr * rr:
            return False
    return True


@njit(cache=True)
def _self_free_ball(q0, kr, pairs, lo, hi, best, iters, qb):  # pragma: no cover
    """``best`` (a verified free configuration's distance, in ``qb``) improved by the ball's draws."""
    J = q0.shape[0]
    R = np.empty((J, 3, 3))
    t = np.empty((J, 3))
    c = np.empty((kr.radius.shape[0], 3))
    n = min(_BALL_DIR.shape[0], max(BALL_MIN, int(_BALL_DIR.shape[0] * best)))
    qs = np.empty((n, J))
    dist = np.full(n, np.inf)
    for m in range(n):
        nrm = 0.0
        for j in range(J):
            nrm += _BALL_DIR[m, j] ** 2
        rad = best * _BALL_RAD[m] ** (1.0 / J) / np.sqrt(nrm)
        for j in range(J):
            qs[m, j] = min(max(q0[j] + rad * _BALL_DIR[m, j], lo[j]), hi[j])
        if _self_free(qs[m], kr, pairs, R, t, c):
            dist[m] = norm_diff(qs[m], q0)
    order = np.argsort(dist)
    tmp = np.empty(J)
    cs, co = pairs[:, 0].copy(), pairs[:, 1].copy()
    for k in range(min(INSIDE_BALL_STARTS, n)):
        m = order[k]
        if dist[m] == np.inf:
            break
        best = _keep_nearer(qs[m], q0, best, qb)
        if free(q0, qs[m], kr, cs, co, np.zeros(3), True, lo, hi, iters, tmp) >= -1e-6:
            best = _keep_nearer(tmp, q0, best, qb)
    return best


@njit(cache=True)
def _exit_starts(q0, p, kr, idx, lb, free_pert, iters):  # pragma: no cover
    """Start offsets of the free projection for a point inside spheres: the perturbations, and per sphere
    holding p its nearest exit alone (the contact on that sphere's surface): deterministic starts near
    the likely answer, so the result depends less on the random directions."""
    J = q0.shape[0]
    n_in = 0
    for k in range(idx.shape[0]):
        n_in += lb[k] < 0
    starts = np.empty((free_pert.shape[0] + n_in, J))
    starts[: free_pert.shape[0]] = free_pert
    tmp = np.empty(J)
    r = free_pert.shape[0]
    for k in range(idx.shape[0]):
        if lb[k] < 0:
            tmp[:] = q0
            touch(q0, q0, kr, idx[k], -1, p, iters, tmp)
            for j in range(J):
                starts[r, j] = tmp[j] - q0[j]
            r += 1
    return starts


@njit(cache=True)
def _point_one(q0, p, kr, lip, reach, root, perts, ball, hash_, iters, cap, threshold, qb):  # pragma: no cover
    """d_c for one sample, searched only below ``threshold`` (>= cap for the exact value).

    ``perts = (outside, inside)``: the perturbed starts of the contact search and of the free
    projection (inside a sphere: no hash or ball helps there, so it gets more starts)."""
    pert, free_pert = perts
    J = q0.shape[0]
    R = np.empty((J, 3, 3))
    t = np.empty((J, 3))
    c = np.empty(3)
    idx, lb, inside, fixed_hit = _point_terms(q0, p, kr, lip, reach, root, R, t, c)
    qb[:] = q0
    if fixed_hit:
        return -cap, EVERYWHERE
    if idx.shape[0] == 0:
        return cap, UNREACHABLE
    if inside:
        starts = _exit_starts(q0, p, kr, idx, lb, free_pert, iters)
        best = _free_best(q0, p, kr, idx, -np.ones(idx.shape[0], dtype=np.int64), False, q0, q0, starts, iters, qb)
        return (-best, OK) if best < np.inf else (-cap, FAILED)
    co = -np.ones(idx.shape[0], dtype=np.int64)
    best = nearest_contact(
        q0, p, kr, idx, co, lb, lip[idx], min(threshold, cap), pert, ball, hash_, iters, qb, BALL_TOP
    )
    return best, (OK if best < min(threshold, cap) else (FAILED if threshold >= cap else OK))


@njit(cache=True)
def _self_one(q0, kr, pairs, pair_lip, lo, hi, pert, ball, hash_, iters, cap, threshold, qb):  # pragma: no cover
    J = q0.shape[0]
    R = np.empty((J, 3, 3))
    t = np.empty((J, 3))
    a, b = np.empty(3), np.empty(3)
    lb, inside, lim, jlim, at = _self_terms(q0, kr, pairs, pair_lip, lo, hi, R, t, a, b)
    qb[:] = q0
    if inside and lim < 0:
        # outside the limits: the nearest point of the box is the clip; if it is self-free it is the
        # nearest point of the free set (box and self-free) too
        clip = np.empty(J)
        for j in range(J):
            clip[j] = min(max(q0[j], lo[j]), hi[j])
        lb_c, _, _, _, _ = _self_terms(clip, kr, pairs, pair_lip, lo, hi, R, t, a, b)
        free_c = True
        for k in range(lb_c.shape[0]):
            free_c = free_c and lb_c[k] * pair_lip[k] >= 1e-5  # every pair clear: g >= 1e-5 m
        if free_c:
            qb[:] = clip
            return -norm_diff(clip, q0), OK
    if inside:
        best = _free_best(q0, np.zeros(3), kr, pairs[:, 0].copy(), pairs[:, 1].copy(), True, lo, hi, pert, iters, qb)
        if best < np.inf and lim >= 0:  # within the limits (faces included): see INSIDE_BALL
            best = _self_free_ball(q0, kr, pairs, lo, hi, best, iters, qb)
        return (-best, OK) if best < np.inf else (-cap, FAILED)
    qb[jlim] = at
    if lim <= threshold:
        threshold = lim
    co = pairs[:, 1].copy()
    tmp = np.empty(J)
    # pairs never read the hash (it serves point candidates only); p is unused for pairs
    best = nearest_contact(
        q0,
        np.zeros(3),
        kr,
        pairs[:, 0].copy(),
        co,
        lb,
        pair_lip,
        threshold,
        pert,
        ball,
        hash_,
        iters,
        tmp,
        SELF_BALL_TOP,
    )
    if best < threshold:
        qb[:] = tmp
        return best, OK
    return threshold, LIMIT


@njit(parallel=True, cache=True)
def point_distance(
    Q0, P, threshold, kr, lip, reach, root, pert, ball, hash_, iters, cap, out_d, out_qb, out_status
):  # pragma: no cover
    """d_c per sample, searched only below ``threshold[m]`` (``cap``: the exact value; less: only whether
    a contact nearer than that exists, ``out_d[m] = threshold[m]`` if none)."""
    (origin, dx, dims), offsets, entries, Qh, Ch = hash_  # parfor bodies take flat arguments only
    for m in prange(Q0.shape[0]):
        hh = ((origin, dx, dims), offsets, entries, Qh, Ch)
        qb = np.empty(Q0.shape[1])
        d, st = _point_one(Q0[m], P[m], kr, lip, reach, root, pert, ball, hh, iters, cap, threshold[m], qb)
        out_d[m], out_status[m] = d, st
        out_qb[m, :] = qb


@njit(parallel=True, cache=True)
def self_distance(
    Q0, kr, pairs, pair_lip, lo, hi, pert, ball, hash_, iters, cap, out_d, out_qb, out_status
):  # pragma: no cover
    (origin, dx, dims), offsets, entries, Qh, Ch = hash_
    for m in prange(Q0.shape[0]):
        hh = ((origin, dx, dims), offsets, entries, Qh, Ch)
        qb = np.empty(Q0.shape[1])
        d, st = _self_one(Q0[m], kr, pairs, pair_lip, lo, hi, pert, ball, hh, iters, cap, cap, qb)
        out_d[m], out_status[m] = d, st
        out_qb[m, :] = qb


@njit(parallel=True, cache=True)
def composite_distance(
    Q0,
    P,
    kr,
    lip,
    reach,
    root,
    pairs,
    pair_lip,
    lo,
    hi,
    pert,
    self_pert,
    ball,
    self_ball,
    hash_,
    iters,
    cap,
    out_d,
    out_qb,
    out_status,
):  # pragma: no cover
    """Eq. 3 per sample, computing only what decides it: when neither term is negative the self term
    is searched only below d_c; a negative term alone decides without the other's exact value."""
    (origin, dx, dims), offsets, entries, Qh, Ch = hash_
    for m in prange(Q0.shape[0]):
        hh = ((origin, dx, dims), offsets, entries, Qh, Ch)
        q0, p = Q0[m], P[m]
        J = q0.shape[0]
        R = np.empty((J, 3, 3))
        t = np.empty((J, 3))
        a, b = np.empty(3), np.empty(3)
        qs = np.empty(J)
        qc = np.empty(J)
        _, self_in, _, _, _ = _self_terms(q0, kr, pairs, pair_lip, lo, hi, R, t, a, b)
        _, _, pt_in, fixed_hit = _point_terms(q0, p, kr, lip, reach, root, R, t, a)
        pt_in = pt_in or fixed_hit
        if self_in and not pt_in:
            d, st = _self_one(q0, kr, pairs, pair_lip, lo, hi, self_pert, self_ball, hh, iters, cap, cap, qs)
            out_d[m], out_status[m] = d, st
            out_qb[m, :] = qs
        elif pt_in and not self_in:
            d, st = _point_one(q0, p, kr, lip, reach, root, pert, ball, hh, iters, cap, cap, qc)
            out_d[m], out_status[m] = d, st
            out_qb[m, :] = qc
        elif pt_in and self_in:
            ds, ss = _self_one(q0, kr, pairs, pair_lip, lo, hi, self_pert, self_ball, hh, iters, cap, cap, qs)
            dc, sc = _point_one(q0, p, kr, lip, reach, root, pert, ball, hh, iters, cap, cap, qc)
            if ss == FAILED or sc == FAILED:  # eq. 3 takes the max of both: one unknown term leaves it unknown
                out_d[m], out_status[m] = -cap, FAILED
                out_qb[m, :] = q0
            elif ds >= dc:
                out_d[m], out_status[m] = ds, ss
                out_qb[m, :] = qs
            else:
                out_d[m], out_status[m] = dc, sc
                out_qb[m, :] = qc
        else:
            dc, sc = _point_one(q0, p, kr, lip, reach, root, pert, ball, hh, iters, cap, cap, qc)
            ds, ss = _self_one(q0, kr, pairs, pair_lip, lo, hi, self_pert, self_ball, hh, iters, cap, dc, qs)
            if ds < dc:
                out_d[m], out_status[m] = ds, ss
                out_qb[m, :] = qs
            else:
                out_d[m], out_status[m] = dc, sc
                out_qb[m, :] = qc
            if sc == FAILED:
                # no contact found for p, d_s decided: the retry searches the point term below d_s only
                out_status[m] = SELF_DECIDED + ss
