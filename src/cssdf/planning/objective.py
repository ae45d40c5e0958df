"""The optimiser's objective (planning/optimize.py) and its exact gradient, compiled.

Why compiled: an evaluation is ~100 operations on arrays of a few dozen samples, so per-operation cost
is the whole of it: torch's made one evaluation ~10 ms on the 2-core machine, and an optimisation makes
~40-60 of them. The torch spline
(planning/spline.py) stays the reference: tests/planning/test_optimize.py feeds both the same input and
checks this gradient against finite differences.

The gradient through the knot accelerations ``m = A(T)^-1 r(q, T)`` (spline.knot_accelerations) uses
the adjoint: with ``G = dL/dm``, ``lam = A^-1 G`` (A is symmetric), ``dL/dr = lam`` and ``dL/dA = -lam
m^T``. A is tridiagonal and diagonally dominant, so both solves are the Thomas algorithm.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


CLIP = 20.0  # the exponent beyond which the penalty inside the margin grows linearly
REASK = 0.25  # a re-linearisation asks the field again at the samples moved more than this share of ``reach``


def penalty(x: np.ndarray, alpha: float, d0: float) -> tuple[np.ndarray, np.ndarray]:
    """``M(x)`` and ``dM/dx`` elementwise for ``x = phi - margin`` (optimize.py's module doc): the kernel's
    penalty in numpy (its tested reference)."""
    a = 1.0 / (alpha * d0)
    out = a * np.exp(-alpha * np.maximum(x, 0.0))
    slope = -alpha * out
    inside = x < 0
    z = -x[inside] / d0
    e = np.exp(np.minimum(z, CLIP))
    out[inside] = (
        e * (1 + np.maximum(z - CLIP, 0.0)) - 1 + a
    )  # continued along its tangent past CLIP: no overflow, still C1
    slope[inside] = -e / d0
    return out, slope


def _matrix(T: np.ndarray) -> np.ndarray:
    n = len(T)
    A = np.zeros((n + 1, n + 1))
    k = np.arange(n)
    A[k, k] += T / 3
    A[k + 1, k + 1] += T / 3
    A[k, k + 1] = A[k + 1, k] = T / 6
    return A


def knot_accelerations(
    q: np.ndarray, T: np.ndarray, v_start: np.ndarray, v_end: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(m (n + 1, dof), A, dq (n, dof))``: spline.knot_accelerations in numpy (the optimiser's final time
    scaling; the kernel solves the same system by Thomas)."""
    dq = (q[1:] - q[:-1]) / T[:, None]
    r = np.empty_like(q)
    r[0] = dq[0] - v_start
    r[1:-1] = dq[1:] - dq[:-1]
    r[-1] = v_end - dq[-1]
    A = _matrix(T)
    return np.linalg.solve(A, r), A, dq


TERMS = ("smooth", "time", "time_reg", "length", "limits", "safety")  # the order of the kernel's terms


@njit(cache=True)
def _tridiagonal_solve(T, rhs, out):  # pragma: no cover
    """``A(T) out = rhs`` (``_matrix``: diagonal ``(T_{k-1} + T_k) / 3``, off-diagonal ``T_k / 6``)."""
    n1, dof = rhs.shape
    c = np.empty(n1)
    for j in range(dof):
        b0 = T[0] / 3.0
        c[0] = (T[0] / 6.0) / b0
        out[0, j] = rhs[0, j] / b0
        for k in range(1, n1):
            diag = T[k - 1] / 3.0 + (T[k] / 3.0 if k < n1 - 1 else 0.0)
            low = T[k - 1] / 6.0
            den = diag - low * c[k - 1]
            c[k] = (T[k] / 6.0) / den if k < n1 - 1 else 0.0
            out[k, j] = (rhs[k, j] - low * out[k - 1, j]) / den
        for k in range(n1 - 2, -1, -1):
            out[k, j] -= c[k] * out[k + 1, j]


@njit(cache=True)
def _sign(v):  # pragma: no cover
    return 1.0 if v > 0 else (-1.0 if v < 0 else 0.0)


@njit(cache=True)
def _cost_nb(
    q, T, vs, ve, lo, hi, vmax, amax, weights, fr, lin_x0, lin_phi0, lin_g0, lin_far, safe, terms, gq, gT
):  # pragma: no cover
    """The objective at control points ``q (n + 1, dof)`` and durations ``T (n,)``: fills ``terms (6,)``
    (``TERMS``), ``gq`` and ``gT`` (its gradient). ``weights``: smooth, time, time_reg, length, limits,
    safety, alpha, d0, margin; ``fr (6, S)``: the per-sample fractions u, s, alpha, beta, gamma, delta
    (``SplineObjective``); the expansion ``lin_*`` is used when ``safe``."""
    n1, dof = q.shape
    n = n1 - 1
    S = fr.shape[1]
    w_smooth, w_time, w_reg, w_len, w_lim, w_safe = (
        weights[0],
        weights[1],
        weights[2],
        weights[3],
        weights[4],
        weights[5],
    )
    alpha, d0, margin = weights[6], weights[7], weights[8]
    dq = np.empty((n, dof))
    for i in range(n):
        for j in range(dof):
            dq[i, j] = (q[i + 1, j] - q[i, j]) / T[i]
    r = np.empty((n1, dof))
    for j in range(dof):
        r[0, j] = dq[0, j] - vs[j]
        for k in range(1, n):
            r[k, j] = dq[k, j] - dq[k - 1, j]
        r[n, j] = ve[j] - dq[n - 1, j]
    m = np.empty((n1, dof))
    _tridiagonal_solve(T, r, m)
    gm = np.zeros((n1, dof))
    gq[:] = 0.0
    gT[:] = 0.0
    g_dq = np.zeros((n, dof))
    for t in range(6):
        terms[t] = 0.0
    a_pen = 1.0 / (alpha * d0)
    xs = np.empty(dof)
    for i in range(n):
        Ti = T[i]
        # smoothness: T_i / 3 (|a|^2 + a.b + |b|^2), a, b the segment's knot accelerations
        quad = 0.0
        for j in range(dof):
            a, b = m[i, j], m[i + 1, j]
            quad += a * a + a * b + b * b
            gm[i, j] += w_smooth * Ti / 3.0 * (2.0 * a + b)
            gm[i + 1, j] += w_smooth * Ti / 3.0 * (a + 2.0 * b)
        terms[0] += w_smooth * Ti / 3.0 * quad
        gT[i] += w_smooth * quad / 3.0 + w_time
        terms[1] += w_time * Ti
        # length
        ell2 = 1e-12
        for j in range(dof):
            d = q[i + 1, j] - q[i, j]
            ell2 += d * d
        ell = math.sqrt(ell2)
        terms[3] += w_len * ell
        for j in range(dof):
            g = w_len * (q[i + 1, j] - q[i, j]) / ell
            gq[i + 1, j] += g
            gq[i, j] -= g
        # the samples: limits and safety, then their adjoint into q, m, T
        T2 = Ti * Ti / 6.0
        for s in range(S):
            fu, fs, fa, fb, fg, fd = fr[0, s], fr[1, s], fr[2, s], fr[3, s], fr[4, s], fr[5, s]
            row = i * S + s
            for j in range(dof):  # the sample's position, read by both terms
                xs[j] = fu * q[i, j] + fs * q[i + 1, j] + T2 * (fa * m[i, j] + fb * m[i + 1, j])
            dM = 0.0
            dist = 0.0
            if safe:
                if lin_far[row]:
                    dd = 1e-18
                    for j in range(dof):
                        e = xs[j] - lin_x0[row, j]
                        dd += e * e
                    dist = math.sqrt(dd)
                    phi = lin_phi0[row] - dist
                else:
                    phi = lin_phi0[row]
                    for j in range(dof):
                        phi += lin_g0[row, j] * (xs[j] - lin_x0[row, j])
                xm = phi - margin
                if xm >= 0.0:
                    M = a_pen * math.exp(-alpha * xm)
                    dM = -alpha * M
                else:
                    z = -xm / d0
                    e = math.exp(min(z, CLIP))
                    M = e * (1.0 + max(z - CLIP, 0.0)) - 1.0 + a_pen
                    dM = -e / d0
                terms[5] += w_safe / S * M
            gT_x = 0.0
            gT_v = 0.0
            for j in range(dof):
                x = xs[j]
                v = dq[i, j] + Ti / 6.0 * (fg * m[i, j] + fd * m[i + 1, j])
                below, above = max(lo[j] - x, 0.0), max(x - hi[j], 0.0)
                ov = max(abs(v) / vmax[j] - 1.0, 0.0)
                terms[4] += w_lim * (100.0 * below * below + 100.0 * above * above + ov * ov)
                gx = w_lim * 200.0 * (above - below)
                gv = w_lim * 2.0 * ov * _sign(v) / vmax[j]
                if safe:
                    if lin_far[row]:
                        gx += w_safe / S * dM * (-(x - lin_x0[row, j]) / dist)
                    else:
                        gx += w_safe / S * dM * lin_g0[row, j]
                gq[i, j] += fu * gx
                gq[i + 1, j] += fs * gx
                gm[i, j] += T2 * fa * gx + Ti / 6.0 * fg * gv
                gm[i + 1, j] += T2 * fb * gx + Ti / 6.0 * fd * gv
                gT_x += Ti / 3.0 * (fa * m[i, j] + fb * m[i + 1, j]) * gx
                gT_v += (fg * m[i, j] + fd * m[i + 1, j]) / 6.0 * gv
                g_dq[i, j] += gv
            gT[i] += gT_x + gT_v
    for i in range(n - 1):
        dT = T[i + 1] - T[i]
        terms[2] += w_reg * dT * dT
        gT[i + 1] += 2.0 * w_reg * dT
        gT[i] -= 2.0 * w_reg * dT
    for k in range(n1):  # the knot accelerations' own limit
        for j in range(dof):
            om = max(abs(m[k, j]) / amax[j] - 1.0, 0.0)
            terms[4] += w_lim * om * om
            gm[k, j] += w_lim * 2.0 * om * _sign(m[k, j]) / amax[j]
    # through m = A^-1 r
    lam = np.empty((n1, dof))
    _tridiagonal_solve(T, gm, lam)
    for i in range(n):
        lm_i, lm_n, cross, gdq_d = 0.0, 0.0, 0.0, 0.0
        for j in range(dof):
            g_dq[i, j] += lam[i, j] - lam[i + 1, j]
            lm_i += lam[i, j] * m[i, j]
            lm_n += lam[i + 1, j] * m[i + 1, j]
            cross += lam[i, j] * m[i + 1, j] + lam[i + 1, j] * m[i, j]
            gdq_d += g_dq[i, j] * (q[i + 1, j] - q[i, j])
        gT[i] -= (lm_i + lm_n) / 3.0 + cross / 6.0 + gdq_d / (T[i] * T[i])
        for j in range(dof):
            gq[i + 1, j] += g_dq[i, j] / T[i]
            gq[i, j] -= g_dq[i, j] / T[i]


class SplineObjective:
    """``__call__(x) -> (value, gradient)`` over ``x = [interior control points (n - 1) * dof, log T (n)]``
    (the layout optimize.py's L-BFGS-B works in). ``clearance``: ``states -> (phi, grad phi)`` or None
    (no safety term); it is asked only by ``linearise`` (optimize.py's module doc)."""

    def __init__(self, knots, limits, config, clearance, margin: float, v_start, v_end) -> None:
        self.q0, self.q1 = np.asarray(knots[0], np.float64), np.asarray(knots[-1], np.float64)
        self.dof, self.n = knots.shape[1], len(knots) - 1
        self.c, self.clearance, self.margin = config, clearance, float(margin)
        # C-contiguous writable float64 copies: the kernel's one compiled signature, whatever the caller's layout
        vec = lambda v: np.array(v, np.float64, order="C")  # noqa: E731
        self.lo, self.hi = vec(limits.lower), vec(limits.upper)
        self.vmax, self.amax = vec(limits.velocity), vec(limits.acceleration)
        self.vs, self.ve = vec(v_start), vec(v_end)
        S = config.samples_per_segment
        s = np.arange(1, S + 1, dtype=np.float64) / S
        u = 1 - s
        # per sample fraction: position weights (alpha, beta multiply T^2 / 6) and velocity weights
        # (gamma, delta multiply T / 6)
        self.s, self.u = s, u
        self.alpha, self.beta = u**3 - u, s**3 - s
        self.gamma, self.delta = 1 - 3 * u**2, 3 * s**2 - 1
        self._fr = np.ascontiguousarray(np.stack([u, s, self.alpha, self.beta, self.gamma, self.delta]))
        c = config
        self._weights = np.array(
            [c.smooth, c.time, c.time_reg, c.length, c.limits, c.safety, c.alpha, c.d0, self.margin], np.float64
        )
        rows = (len(knots) - 1) * S
        self._none = (np.zeros((rows, self.dof)), np.zeros(rows), np.zeros((rows, self.dof)), np.zeros(rows, bool))
        self.evaluations = self.asked = self.linearisations = 0
        self._linear: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None  # x0, phi0, grad0, far
        self.last_terms: dict[str, float] = {}

    def unpack(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        inner = np.asarray(x[: (self.n - 1) * self.dof], np.float64).reshape(self.n - 1, self.dof)
        return np.concatenate([self.q0[None], inner, self.q1[None]]), np.exp(
            np.asarray(x[(self.n - 1) * self.dof :], np.float64)
        )

    def samples(self, q: np.ndarray, m: np.ndarray, T: np.ndarray) -> np.ndarray:
        """Positions ``(n, S, dof)`` (spline.sample)."""
        T2 = (T**2 / 6)[:, None, None]
        return (
            self.u[None, :, None] * q[:-1, None]
            + self.s[None, :, None] * q[1:, None]
            + T2 * (self.alpha[None, :, None] * m[:-1, None] + self.beta[None, :, None] * m[1:, None])
        )

    def velocities(self, q: np.ndarray, m: np.ndarray, T: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Velocities ``(n, S, dof)`` (spline.velocities): the kernel's, in numpy (its tested reference)."""
        return dq[:, None] + (T / 6)[:, None, None] * (
            self.gamma[None, :, None] * m[:-1, None] + self.delta[None, :, None] * m[1:, None]
        )

    def _samples_of(self, x: np.ndarray) -> np.ndarray:
        """``(n * S, dof)``: the samples of the trajectory ``x``."""
        q, T = self.unpack(x)
        m, _, _ = knot_accelerations(q, T, self.vs, self.ve)
        return self.samples(q, m, T).reshape(-1, self.dof)

    def linearise(self, x: np.ndarray) -> None:
        """Ask the field at the samples of ``x``: the expansion points until the next call. The first call
        asks every sample; a later one only those more than ``REASK * reach`` from their expansion point
        (the others keep theirs: within that distance the first-order expansion's error is second order,
        and the bound about a truncated answer is exact in its argument)."""
        flat = self._samples_of(x)
        if self._linear is None:
            ask = np.ones(len(flat), bool)
            x0, phi0, g0, far0 = flat.copy(), np.empty(len(flat)), np.zeros(flat.shape), np.zeros(len(flat), bool)
        else:
            x0, phi0, g0, far0 = (a.copy() for a in self._linear)
            ask = np.linalg.norm(flat - x0, axis=1) > REASK * self.c.reach
        if ask.any():
            phi, grad = self.clearance(flat[ask])
            far = phi >= self.margin + self.c.reach  # answered at the truncation (``expansion``)
            x0[ask], phi0[ask], far0[ask] = flat[ask], phi, far
            g0[ask] = np.where(far[:, None], 0.0, grad)
        self._linear = (x0, phi0, g0, far0)
        self.asked += int(ask.sum())
        self.linearisations += 1

    def expansion(self, flat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``phi`` at the samples ``flat (M, dof)`` and its gradient, from the last ``linearise``: first
        order about a sample the field answered below the truncation; about one it answered at the
        truncation, the 1-Lipschitz bound ``phi0 - |x - x0|`` (the true field cannot drop faster), so a
        sample that wanders far from where the field was asked meets the penalty instead of an unseen
        obstacle. The kernel computes the same; this numpy form is its tested reference."""
        x0, phi0, g0, far = self._linear
        d = flat - x0
        dist = np.sqrt((d * d).sum(1) + 1e-18)
        phi = np.where(far, phi0 - dist, phi0 + np.einsum("md,md->m", g0, d))
        return phi, np.where(far[:, None], -d / dist[:, None], g0)

    def moved(self, x: np.ndarray) -> float:
        """How far (rad) the samples of ``x`` are from where the field was last asked."""
        return float(np.max(np.linalg.norm(self._samples_of(x) - self._linear[0], axis=1)))

    def __call__(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        self.evaluations += 1
        q, T = self.unpack(x)
        safe = self.clearance is not None and self.c.safety > 0
        if safe and self._linear is None:  # asked before any linearisation: the field at x itself
            self.linearise(x)
        lin = self._linear if safe else self._none
        terms, gq, gT = np.empty(6), np.empty_like(q), np.empty_like(T)
        _cost_nb(
            q,
            T,
            self.vs,
            self.ve,
            self.lo,
            self.hi,
            self.vmax,
            self.amax,
            self._weights,
            self._fr,
            *lin,
            safe,
            terms,
            gq,
            gT,
        )
        self.last_terms = dict(zip(TERMS, terms.tolist()))
        grad = np.concatenate([gq[1:-1].ravel(), gT * T])  # d/dlog T = T d/dT
        return float(terms.sum()), grad
