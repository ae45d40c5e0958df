"""The optimiser's objective (planning/optimize.py) and its exact gradient in numpy.

Why not autograd: an evaluation of the spline objective is ~100 small tensor operations, and torch's
per-operation cost made one evaluation ~10 ms on the 2-core machine (forward and backward) -- more than
the field calls it was meant to sit beside. The same terms in numpy with a hand-written adjoint are
~1 ms. The torch spline (planning/spline.py) stays the reference: tests/planning/test_optimize.py feeds
both the same input and checks this gradient against finite differences.

The gradient through the knot accelerations ``m = A(T)^-1 r(q, T)`` (spline.knot_accelerations) uses
the adjoint: with ``G = dL/dm``, ``lam = A^-1 G`` (A is symmetric), ``dL/dr = lam`` and ``dL/dA = -lam
m^T``.
"""

from __future__ import annotations

import numpy as np


CLIP = 20.0  # the exponent beyond which the penalty inside the margin grows linearly


def penalty(x: np.ndarray, alpha: float, d0: float) -> tuple[np.ndarray, np.ndarray]:
    """``M(x)`` and ``dM/dx`` elementwise for ``x = phi - margin`` (module doc)."""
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
    """``(m (n + 1, dof), A, dq (n, dof))``: spline.knot_accelerations in numpy, with what the adjoint reuses."""
    dq = (q[1:] - q[:-1]) / T[:, None]
    r = np.empty_like(q)
    r[0] = dq[0] - v_start
    r[1:-1] = dq[1:] - dq[:-1]
    r[-1] = v_end - dq[-1]
    A = _matrix(T)
    return np.linalg.solve(A, r), A, dq


class SplineObjective:
    """``__call__(x) -> (value, gradient)`` over ``x = [interior control points (n - 1) * dof, log T (n)]``
    (the layout optimize.py's L-BFGS-B works in). ``clearance``: ``states -> (phi, grad phi)`` or None
    (no safety term); it is asked only by ``linearise`` (optimize.py's module doc)."""

    def __init__(self, knots, limits, config, clearance, margin: float, v_start, v_end) -> None:
        self.q0, self.q1 = np.asarray(knots[0], np.float64), np.asarray(knots[-1], np.float64)
        self.dof, self.n = knots.shape[1], len(knots) - 1
        self.c, self.clearance, self.margin = config, clearance, float(margin)
        self.lo, self.hi = np.asarray(limits.lower, np.float64), np.asarray(limits.upper, np.float64)
        self.vmax, self.amax = np.asarray(limits.velocity, np.float64), np.asarray(limits.acceleration, np.float64)
        self.vs, self.ve = np.asarray(v_start, np.float64), np.asarray(v_end, np.float64)
        S = config.samples_per_segment
        s = np.arange(1, S + 1, dtype=np.float64) / S
        u = 1 - s
        # per sample fraction: position weights (alpha, beta multiply T^2 / 6) and velocity weights
        # (gamma, delta multiply T / 6)
        self.s, self.u = s, u
        self.alpha, self.beta = u**3 - u, s**3 - s
        self.gamma, self.delta = 1 - 3 * u**2, 3 * s**2 - 1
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
        """Velocities ``(n, S, dof)`` (spline.velocities)."""
        return dq[:, None] + (T / 6)[:, None, None] * (
            self.gamma[None, :, None] * m[:-1, None] + self.delta[None, :, None] * m[1:, None]
        )

    def _samples_of(self, x: np.ndarray) -> np.ndarray:
        """``(n * S, dof)``: the samples of the trajectory ``x``."""
        q, T = self.unpack(x)
        m, _, _ = knot_accelerations(q, T, self.vs, self.ve)
        return self.samples(q, m, T).reshape(-1, self.dof)

    def linearise(self, x: np.ndarray) -> None:
        """Ask the field once at the samples of ``x``: the expansion point until the next call."""
        flat = self._samples_of(x)
        phi, grad = self.clearance(flat)
        far = phi >= self.margin + self.c.reach  # answered at the truncation (``expansion``)
        self._linear = (flat, phi, np.where(far[:, None], 0.0, grad), far)
        self.asked += len(flat)
        self.linearisations += 1

    def expansion(self, flat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``phi`` at the samples ``flat (M, dof)`` and its gradient, from the last ``linearise``: first
        order about a sample the field answered below the truncation; about one it answered at the
        truncation, the 1-Lipschitz bound ``phi0 - |x - x0|`` (the true field cannot drop faster), so a
        sample that wanders far from where the field was asked meets the penalty instead of an unseen
        obstacle."""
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
        c, dof = self.c, self.dof
        q, T = self.unpack(x)
        m, A, dq = knot_accelerations(q, T, self.vs, self.ve)
        X = self.samples(q, m, T)
        V = self.velocities(q, m, T, dq)
        gq, gm, gT = np.zeros_like(q), np.zeros_like(m), np.zeros_like(T)
        gX, gV = np.zeros_like(X), np.zeros_like(V)
        terms = {}
        # smoothness: sum_i T_i / 3 |a|^2 + a.b + |b|^2 (a, b: the segment's knot accelerations)
        a, b = m[:-1], m[1:]
        quad = (a * a + a * b + b * b).sum(1)
        terms["smooth"] = c.smooth * float((T / 3 * quad).sum())
        gm[:-1] += c.smooth * (T / 3)[:, None] * (2 * a + b)
        gm[1:] += c.smooth * (T / 3)[:, None] * (a + 2 * b)
        gT += c.smooth * quad / 3
        terms["time"] = c.time * float(T.sum())
        gT += c.time
        dT = T[1:] - T[:-1]
        terms["time_reg"] = c.time_reg * float((dT**2).sum())
        gT[1:] += 2 * c.time_reg * dT
        gT[:-1] -= 2 * c.time_reg * dT
        d = q[1:] - q[:-1]
        ell = np.sqrt((d**2).sum(1) + 1e-12)
        terms["length"] = c.length * float(ell.sum())
        gq[1:] += c.length * d / ell[:, None]
        gq[:-1] -= c.length * d / ell[:, None]
        below, above = np.maximum(self.lo - X, 0.0), np.maximum(X - self.hi, 0.0)
        ov, om = np.maximum(np.abs(V) / self.vmax - 1, 0.0), np.maximum(np.abs(m) / self.amax - 1, 0.0)
        terms["limits"] = c.limits * float(
            100 * (below**2).sum() + 100 * (above**2).sum() + (ov**2).sum() + (om**2).sum()
        )
        gX += c.limits * 200 * (above - below)
        gV += c.limits * 2 * ov * np.sign(V) / self.vmax
        gm += c.limits * 2 * om * np.sign(m) / self.amax
        terms["safety"] = 0.0
        if self.clearance is not None and c.safety > 0:
            phi, dphi = self.expansion(X.reshape(-1, dof))
            M, dM = penalty(phi - self.margin, c.alpha, c.d0)
            w = c.safety / c.samples_per_segment
            terms["safety"] = w * float(M.sum())
            gX += (w * dM[:, None] * dphi).reshape(X.shape)
        # positions: X = u q_i + s q_{i+1} + T_i^2 / 6 (alpha m_i + beta m_{i+1})
        u, s = self.u[None, :, None], self.s[None, :, None]
        al, be = self.alpha[None, :, None], self.beta[None, :, None]
        T2 = (T**2 / 6)[:, None, None]
        gq[:-1] += (u * gX).sum(1)
        gq[1:] += (s * gX).sum(1)
        gm[:-1] += (T2 * al * gX).sum(1)
        gm[1:] += (T2 * be * gX).sum(1)
        gT += (T[:, None, None] / 3 * (al * m[:-1, None] + be * m[1:, None]) * gX).sum((1, 2))
        # velocities: V = dq_i + T_i / 6 (gamma m_i + delta m_{i+1}), dq_i = (q_{i+1} - q_i) / T_i
        ga, de = self.gamma[None, :, None], self.delta[None, :, None]
        g_dq = gV.sum(1)
        gm[:-1] += ((T / 6)[:, None, None] * ga * gV).sum(1)
        gm[1:] += ((T / 6)[:, None, None] * de * gV).sum(1)
        gT += ((ga * m[:-1, None] + de * m[1:, None]) / 6 * gV).sum((1, 2))
        # through m = A^-1 r: lam = A^-1 dL/dm; r_0 = dq_0 - v_s, r_k = dq_k - dq_{k-1}, r_n = v_e - dq_{n-1}
        lam = np.linalg.solve(A, gm)
        g_dq += lam[:-1] - lam[1:]
        lm = (lam * m).sum(1)  # lam_k . m_k
        cross = (lam[:-1] * m[1:]).sum(1) + (lam[1:] * m[:-1]).sum(1)
        gT -= (lm[:-1] + lm[1:]) / 3 + cross / 6
        gT -= (g_dq * (q[1:] - q[:-1])).sum(1) / T**2
        gq[1:] += g_dq / T[:, None]
        gq[:-1] -= g_dq / T[:, None]
        self.last_terms = terms
        grad = np.concatenate([gq[1:-1].ravel(), gT * T])  # d/dlog T = T d/dT
        return float(sum(terms.values())), grad
