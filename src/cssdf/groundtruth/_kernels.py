"""Compiled kernels of the exact oracle: per-row kinematics, projections onto contact surfaces.

Everything is float64 and works on one configuration at a time inside ``prange`` loops, so that a
batch of (q, p) samples costs no Python per sample. Conventions:

- ``h_s(q) = |c_s(q) - p| - r_s`` (sphere s against point p); ``g_ij(q) = |c_i - c_j| - r_i - r_j``.
- ``touch``: the nearest configuration to ``q0`` on one surface ``h = 0``, by the scheme that was seen to
  converge (``shared/notes/groundtruth-projection.md``): a Newton step onto the surface plus a tangential
  step that shrinks ``|q - q0|``, clipped; the last 20 % of iterations Newton only.
- ``free``: the nearest configuration to ``q0`` where *every* constraint holds at once (all spheres clear
  of p, or all pairs clear and inside the joint limits): sequential QP, each step solving the linearised
  problem exactly over the near-active constraints by Hildreth's dual coordinate ascent.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..robots._fk_kernels import centre, fk_of, fk_upto  # noqa: F401  (re-exported for the drivers)

STEP_CLIP = 0.3  # rad: largest step per iteration
TOL = 1e-4  # m: a surface is reached when |h| < TOL
ACTIVE = 0.05  # m: constraints closer than this join the free projection's working set (and stay in it)
FREE_MARGIN = 2e-5  # m: target clearance of the free projection (so the answer verifies as free)
TANGENTIAL = (
    0.3  # share of the tangential offset removed per touch() iteration (0.5 measured worse: planar max error 1.9 cells)
)
STOP_STEP = 1e-8  # rad: touch() stops once a step is this small


@njit(cache=True, inline="always")
def add_grad(R, t, anc, revolute, axis, b, c, n, sign, g):  # pragma: no cover
    """``g += sign * n^T dc/dq`` for a point ``c`` fixed to body ``b``."""
    if b < 0:
        return
    for k in range(g.shape[0]):
        if not anc[b, k]:
            continue
        w0 = R[k, 0, 0] * axis[k, 0] + R[k, 0, 1] * axis[k, 1] + R[k, 0, 2] * axis[k, 2]
        w1 = R[k, 1, 0] * axis[k, 0] + R[k, 1, 1] * axis[k, 1] + R[k, 1, 2] * axis[k, 2]
        w2 = R[k, 2, 0] * axis[k, 0] + R[k, 2, 1] * axis[k, 1] + R[k, 2, 2] * axis[k, 2]
        if revolute[k]:
            d0, d1, d2 = c[0] - t[k, 0], c[1] - t[k, 1], c[2] - t[k, 2]
            v0, v1, v2 = w1 * d2 - w2 * d1, w2 * d0 - w0 * d2, w0 * d1 - w1 * d0
        else:
            v0, v1, v2 = w0, w1, w2
        g[k] += sign * (n[0] * v0 + n[1] * v1 + n[2] * v2)


@njit(cache=True, inline="always")
def contact_value(kr, s, o, p, R, t, ci, co):  # pragma: no cover
    """``h`` (o < 0: sphere s vs point p) or ``g_so`` (o >= 0: pair) for frames ``R, t``; the two
    centres are left in ``ci`` and ``co``."""
    body, local, radius = kr.body, kr.local, kr.radius
    centre(R, t, body, local, s, ci)
    if o >= 0:
        centre(R, t, body, local, o, co)
        rr = radius[s] + radius[o]
    else:
        co[0], co[1], co[2] = p[0], p[1], p[2]
        rr = radius[s]
    return np.sqrt((ci[0] - co[0]) ** 2 + (ci[1] - co[1]) ** 2 + (ci[2] - co[2]) ** 2) - rr


@njit(cache=True, inline="always")
def constraint(q, kr, s, o, p, R, t, ci, co, n, g):  # pragma: no cover
    """Value and gradient of ``h`` (o < 0: sphere s vs point p) or ``g_so`` (o >= 0: pair)."""
    revolute, axis, body, anc = kr.revolute, kr.axis, kr.body, kr.ancestors
    value = contact_value(kr, s, o, p, R, t, ci, co)
    d0, d1, d2 = ci[0] - co[0], ci[1] - co[1], ci[2] - co[2]
    dist = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    if dist < 1e-12:
        n[0], n[1], n[2] = 1.0, 0.0, 0.0
    else:
        n[0], n[1], n[2] = d0 / dist, d1 / dist, d2 / dist
    g[:] = 0.0
    add_grad(R, t, anc, revolute, axis, body[s], ci, n, 1.0, g)
    if o >= 0:
        add_grad(R, t, anc, revolute, axis, body[o], co, n, -1.0, g)
    return value


@njit(cache=True, inline="always")
def _dots(g, q, q0):  # pragma: no cover
    """``(|g|^2, (q - q0) . g)``: what the tangential steps need."""
    gg = 0.0
    vg = 0.0
    for k in range(g.shape[0]):
        gg += g[k] * g[k]
        vg += (q[k] - q0[k]) * g[k]
    return gg, vg


@njit(cache=True, inline="always")
def depth(kr, s, o):  # pragma: no cover
    """How many leading joints place sphere s (and o, a pair's other sphere): ``fk_upto``'s ``n``."""
    body = kr.body
    b = body[s] if o < 0 else max(body[s], body[o])
    return b + 1


@njit(cache=True, inline="always")
def _h(q, kr, s, o, p, R, t, ci, co, n, g):  # pragma: no cover
    fk_upto(q, depth(kr, s, o), kr.parent, kr.revolute, kr.P_R, kr.P_t, kr.P_K, kr.P_K2, kr.axis, R, t)
    return constraint(q, kr, s, o, p, R, t, ci, co, n, g)


@njit(cache=True)
def _retract(q, kr, s, o, p, R, t, ci, co, n, g, steps):  # pragma: no cover
    """Newton steps along the gradient back onto ``h = 0``; returns the final ``|h|``."""
    J = q.shape[0]
    h = np.inf
    for _ in range(steps):
        h = _h(q, kr, s, o, p, R, t, ci, co, n, g)
        if abs(h) < 0.01 * TOL:
            return abs(h)
        gg = 0.0
        for k in range(J):
            gg += g[k] * g[k]
        if gg < 1e-14:
            return np.inf
        norm2 = h * h / gg
        scale = 1.0 if norm2 <= STEP_CLIP * STEP_CLIP else STEP_CLIP / np.sqrt(norm2)
        for k in range(J):
            q[k] -= scale * h * g[k] / gg
    return abs(_h(q, kr, s, o, p, R, t, ci, co, n, g))


@njit(cache=True)
def touch(q0, start, kr, s, o, p, iters, out):  # pragma: no cover
    """Onto ``h = 0`` near the nearest point to ``q0``; returns the final ``|h|`` (converged: < TOL).

    The scheme of the notes: a Newton step onto the surface plus a tangential step that shrinks
    ``|q - q0|``, clipped; Newton only for the last 20 %; then Newton retraction onto the surface.
    On strongly curved surfaces this stops short of the stationary point: ``polish`` finishes.
    """
    J = q0.shape[0]
    R = np.empty((J, 3, 3))
    t = np.empty((J, 3))
    ci, co, n = np.empty(3), np.empty(3), np.empty(3)
    g = np.empty(J)
    q = start.copy()
    step = np.empty(J)
    for it in range(iters):
        h = _h(q, kr, s, o, p, R, t, ci, co, n, g)
        gg, vg = _dots(g, q, q0)
        if gg < 1e-14:
            return np.inf
        tangential = it < 0.8 * iters
        norm2 = 0.0
        for k in range(J):
            step[k] = -h * g[k] / gg
            if tangential:
                step[k] -= TANGENTIAL * ((q[k] - q0[k]) - vg * g[k] / gg)
            norm2 += step[k] * step[k]
        scale = 1.0 if norm2 <= STEP_CLIP * STEP_CLIP else STEP_CLIP / np.sqrt(norm2)
        for k in range(J):
            q[k] += scale * step[k]
        if norm2 < STOP_STEP * STOP_STEP:  # converged: on the surface, (phase 1) little tangential part left
            break
    out[:] = q
    return _retract(out, kr, s, o, p, R, t, ci, co, n, g, 20)


@njit(cache=True)
def polish(q0, q, kr, s, o, p, iters):  # pragma: no cover
    """Monotone descent of ``|q - q0|`` on the surface ``h = 0`` (q updated in place; returns it).

    A step against the tangential part of ``q - q0``, retracted by Newton steps, is accepted only if it
    brings q closer to q0 (the step halves otherwise), so it cannot oscillate; it stops at the
    stationary point (``q - q0`` parallel to the surface normal).
    """
    J = q0.shape[0]
    R = np.empty((J, 3, 3))
    t = np.empty((J, 3))
    ci, co, n = np.empty(3), np.empty(3), np.empty(3)
    g = np.empty(J)
    step = np.empty(J)
    trial = np.empty(J)
    beta = 1.0
    dist = norm_diff(q, q0)
    for _ in range(iters):
        _h(q, kr, s, o, p, R, t, ci, co, n, g)
        gg, vg = _dots(g, q, q0)
        if gg < 1e-14:
            break
        perp2 = 0.0
        for k in range(J):
            step[k] = (q[k] - q0[k]) - vg * g[k] / gg
            perp2 += step[k] * step[k]
        if perp2 < 1e-18:
            break
        for k in range(J):
            trial[k] = q[k] - beta * step[k]
        if _retract(trial, kr, s, o, p, R, t, ci, co, n, g, 8) < 0.1 * TOL and norm_diff(trial, q0) < dist:
            q[:] = trial
            dist = norm_diff(q, q0)
            beta = min(1.0, 2.0 * beta)
        else:
            beta *= 0.5
            if beta < 1e-4:
                break
    return q


@njit(cache=True)
def free(q0, start, kr, cs, co_, p, use_limits, lo, hi, iters, out):  # pragma: no cover
    """Nearest configuration to ``q0`` with every constraint ``k`` clear (``h_k >= 0``) and, with
    ``use_limits``, inside ``[lo, hi]``. Returns the worst constraint value at the answer (free: >= 0)."""
    J = q0.shape[0]
    K = cs.shape[0]
    R = np.empty((J, 3, 3))
    t = np.empty((J, 3))
    ci, cc, n = np.empty(3), np.empty(3), np.empty(3)
    G = np.empty((K + 2 * J, J))
    b = np.empty(K + 2 * J)
    gk = np.empty(J)
    lam = np.empty(K + 2 * J)
    x = np.empty(J)
    sticky = np.zeros(K, dtype=np.bool_)  # a constraint once near stays linearised: no oscillation
    q = start.copy()
    worst = -np.inf
    for it in range(iters + 1):
        fk_of(q, kr, R, t)
        m = 0
        worst = np.inf
        for k in range(K):
            # far constraints need only their value (the same number constraint() computes): the
            # gradient is built for the working set alone
            if sticky[k]:
                hk = constraint(q, kr, cs[k], co_[k], p, R, t, ci, cc, n, gk)
            else:
                hk = contact_value(kr, cs[k], co_[k], p, R, t, ci, cc)
                if hk < ACTIVE:
                    sticky[k] = True
                    hk = constraint(q, kr, cs[k], co_[k], p, R, t, ci, cc, n, gk)
            worst = min(worst, hk)
            if sticky[k]:
                # linearised: hk + gk (x - q) >= margin  <=>  gk x >= margin - hk + gk q
                bk = FREE_MARGIN - hk
                for j in range(J):
                    G[m, j] = gk[j]
                    bk += gk[j] * q[j]
                b[m] = bk
                m += 1
        if use_limits:
            for j in range(J):
                worst = min(worst, q[j] - lo[j], hi[j] - q[j])
                for sgn in (1.0, -1.0):
                    G[m, :] = 0.0
                    G[m, j] = sgn
                    b[m] = lo[j] if sgn > 0 else -hi[j]
                    m += 1
        if it == iters:
            break
        # anchor at q0 for most iterations (nearest point), at q for the last 20 % (feasibility only)
        anchor = q0 if it < 0.8 * iters else q
        for j in range(J):
            x[j] = anchor[j]
        lam[:m] = 0.0
        for sweep in range(60):  # Hildreth: min |x - anchor|^2 s.t. G x >= b, x = anchor + G^T lam
            delta = 0.0
            for r in range(m):
                gn = 0.0
                gx = 0.0
                for j in range(J):
                    gn += G[r, j] * G[r, j]
                    gx += G[r, j] * x[j]
                if gn < 1e-14:
                    continue
                new = max(0.0, lam[r] + (b[r] - gx) / gn)
                dl = new - lam[r]
                if dl != 0.0:
                    lam[r] = new
                    for j in range(J):
                        x[j] += dl * G[r, j]
                    delta = max(delta, abs(dl))
            if delta < 1e-12:
                break
        norm2 = 0.0
        for j in range(J):
            norm2 += (x[j] - q[j]) ** 2
        scale = 1.0
        if norm2 > STEP_CLIP * STEP_CLIP:
            scale = STEP_CLIP / np.sqrt(norm2)
        for j in range(J):
            q[j] += scale * (x[j] - q[j])
        if norm2 < 1e-18 and worst >= 0.0:  # a fixed point that is already free: done
            fk_of(q, kr, R, t)
            worst = np.inf
            for k in range(K):
                worst = min(worst, contact_value(kr, cs[k], co_[k], p, R, t, ci, cc))
            if use_limits:
                for j in range(J):
                    worst = min(worst, q[j] - lo[j], hi[j] - q[j])
            break
    out[:] = q
    return worst


@njit(cache=True, inline="always")
def start_from(q0, pert, e, out):  # pragma: no cover
    """Start ``e`` of a multi-start search: ``q0`` itself (e = 0) or ``q0 + pert[e - 1]``."""
    for j in range(q0.shape[0]):
        out[j] = q0[j] + (pert[e - 1, j] if e > 0 else 0.0)


@njit(cache=True, inline="always")
def norm_diff(a, b):  # pragma: no cover
    s = 0.0
    for k in range(a.shape[0]):
        s += (a[k] - b[k]) ** 2
    return np.sqrt(s)
