"""The paper's trajectory: a C2 cubic spline through control points ``q (n + 1, dof)`` with segment
durations ``T (n,)``, the knot accelerations ``m (n + 1, dof)`` fixed by continuity and the end
velocities (the linear system below). In torch, so that the optimiser differentiates through it.

On segment i with ``s = t / T_i`` in [0, 1]:
  ``q(s) = (1 - s) q_i + s q_{i+1} + T_i^2 / 6 [((1 - s)^3 - (1 - s)) m_i + (s^3 - s) m_{i+1}]``,
  ``v(s) = (q_{i+1} - q_i) / T_i + T_i / 6 [(1 - 3 (1 - s)^2) m_i + (3 s^2 - 1) m_{i+1}]``,
  ``a(s) = (1 - s) m_i + s m_{i+1}``,
so ``v`` at the segment's start is the paper's ``(q_{i+1} - q_i) / T_i - T_i/3 m_i - T_i/6 m_{i+1}`` and the
integral of ``|a|^2`` over it is ``T_i / 3 tr(m_j^T K_2 m_j)`` (the smoothness term).
"""

from __future__ import annotations

import numpy as np
import torch


def knot_accelerations(q: torch.Tensor, T: torch.Tensor, v_start: torch.Tensor, v_end: torch.Tensor) -> torch.Tensor:
    """``m (n + 1, dof)`` from ``q (n + 1, dof)``, ``T (n,)`` and the end velocities ``(dof,)``: velocity
    continuity at the n - 1 interior knots and the two end conditions."""
    n = T.shape[0]
    dq = (q[1:] - q[:-1]) / T[:, None]  # (n, dof) chord slopes
    A = torch.zeros(n + 1, n + 1, dtype=q.dtype)
    idx = torch.arange(n)
    # end velocity of segment i - 1 = start velocity of segment i, for knots 1 .. n - 1
    A[idx[1:], idx[1:] - 1] = T[:-1] / 6
    A[idx[1:], idx[1:]] = T[:-1] / 3 + T[1:] / 3
    A[idx[1:], idx[1:] + 1] = T[1:] / 6
    rhs = torch.zeros_like(q)
    rhs[1:n] = dq[1:] - dq[:-1]
    A[0, 0], A[0, 1] = T[0] / 3, T[0] / 6
    rhs[0] = dq[0] - v_start
    A[n, n - 1], A[n, n] = T[-1] / 6, T[-1] / 3
    rhs[n] = v_end - dq[-1]
    return torch.linalg.solve(A, rhs)


def smoothness(m: torch.Tensor, T: torch.Tensor) -> torch.Tensor:
    """Integral of ``|a(t)|^2`` over the whole trajectory."""
    a, b = m[:-1], m[1:]
    return (T / 3 * (a * a + a * b + b * b).sum(1)).sum()


def sample(q: torch.Tensor, m: torch.Tensor, T: torch.Tensor, s: torch.Tensor) -> torch.Tensor:
    """Positions ``(n, len(s), dof)`` at fractions ``s`` of every segment."""
    s = s[None, :, None]
    u = 1 - s
    Ti = T[:, None, None]
    return u * q[:-1, None] + s * q[1:, None] + Ti**2 / 6 * ((u**3 - u) * m[:-1, None] + (s**3 - s) * m[1:, None])


def velocities(q: torch.Tensor, m: torch.Tensor, T: torch.Tensor, s: torch.Tensor) -> torch.Tensor:
    """Velocities ``(n, len(s), dof)`` at fractions ``s`` of every segment."""
    s = s[None, :, None]
    Ti = T[:, None, None]
    return (q[1:, None] - q[:-1, None]) / Ti + Ti / 6 * (
        (1 - 3 * (1 - s) ** 2) * m[:-1, None] + (3 * s**2 - 1) * m[1:, None]
    )


def peak_speed(q: np.ndarray, m: np.ndarray, T: np.ndarray) -> np.ndarray:
    """``(dof,)`` the largest ``|v|`` per joint over the whole trajectory, exactly: ``v`` is quadratic on
    each segment, so its extremes are at the ends or where ``a = 0`` (``s = m_i / (m_i - m_{i+1})``)."""
    a, b = m[:-1], m[1:]
    with np.errstate(divide="ignore", invalid="ignore"):
        s_star = np.where(np.abs(a - b) > 1e-12, a / (a - b), 0.0)
    s_star = np.clip(s_star, 0.0, 1.0)
    Ti = T[:, None]
    chord = (q[1:] - q[:-1]) / Ti

    def v(s):
        return chord + Ti / 6 * ((1 - 3 * (1 - s) ** 2) * a + (3 * s**2 - 1) * b)

    return np.max(np.abs(np.stack([v(np.zeros_like(a)), v(np.ones_like(a)), v(s_star)])), axis=(0, 1))


def time_scale(q: np.ndarray, m: np.ndarray, T: np.ndarray, velocity: np.ndarray, acceleration: np.ndarray) -> float:
    """The factor ``k >= 1`` by which stretching every duration (``T -> k T``: velocities / k,
    accelerations / k^2, the path unchanged) brings the trajectory within both limits."""
    k_v = float(np.max(peak_speed(q, m, T) / velocity))
    k_a = float(np.sqrt(np.max(np.abs(m) / acceleration)))
    return max(1.0, k_v, k_a) * (1 + 1e-9)


def dense_states(
    q: np.ndarray, T: np.ndarray, v_start: np.ndarray, v_end: np.ndarray, max_step: float
) -> tuple[np.ndarray, np.ndarray]:
    """``(states (K, dof), times (K,))`` along the spline, consecutive states at most ``max_step`` rad apart
    (each segment is sampled finely enough for its length plus the spline's bulge, then checked). numpy:
    the torch path's per-operation cost was ~30 ms a plan."""
    q, T = np.asarray(q, np.float64), np.asarray(T, np.float64)
    m = _knot_accelerations_np(q, T, np.asarray(v_start, np.float64), np.asarray(v_end, np.float64))
    states, times, t0 = [q[:1]], [np.zeros(1)], 0.0
    for i in range(len(T)):
        k = max(2, int(np.ceil(1.5 * np.linalg.norm(q[i + 1] - q[i]) / max_step)) + 1)
        while True:
            s = np.linspace(0.0, 1.0, k)[1:, None]
            u = 1 - s
            x = u * q[i] + s * q[i + 1] + T[i] ** 2 / 6 * ((u**3 - u) * m[i] + (s**3 - s) * m[i + 1])
            prev = np.concatenate([states[-1][-1:], x[:-1]])
            if np.max(np.linalg.norm(x - prev, axis=1)) <= max_step:
                break
            k = 2 * k
        x[-1] = q[i + 1]
        states.append(x)
        times.append(t0 + s[:, 0] * T[i])
        t0 += T[i]
    return np.concatenate(states), np.concatenate(times)


def _knot_accelerations_np(q: np.ndarray, T: np.ndarray, v_start: np.ndarray, v_end: np.ndarray) -> np.ndarray:
    """``knot_accelerations`` in numpy (the same linear system)."""
    n = len(T)
    dq = (q[1:] - q[:-1]) / T[:, None]
    A = np.zeros((n + 1, n + 1))
    k = np.arange(n)
    A[k, k] += T / 3
    A[k + 1, k + 1] += T / 3
    A[k, k + 1] = A[k + 1, k] = T / 6
    r = np.empty_like(q)
    r[0] = dq[0] - v_start
    r[1:-1] = dq[1:] - dq[:-1]
    r[-1] = v_end - dq[-1]
    return np.linalg.solve(A, r)
