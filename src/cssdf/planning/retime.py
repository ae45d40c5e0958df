"""Time stamps for a polyline that stops at each vertex (sampling paths, approach joins).

Each segment follows the straight line with the rest-to-rest cubic ``s(u) = 3u^2 - 2u^3``, ``u = t / T``:
peak speed ``1.5 L_j / T`` and peak acceleration ``6 L_j / T^2`` per joint j, so the shortest
``T = max_j max(1.5 |dq_j| / v_j, sqrt(6 |dq_j| / a_j))`` keeps both limits. The path is the polyline
itself, so the verified motion is unchanged by the timing.
"""

from __future__ import annotations

import numpy as np

from ..robots.motion import densify


def segment_durations(path: np.ndarray, velocity: np.ndarray, acceleration: np.ndarray) -> np.ndarray:
    d = np.abs(np.diff(path, axis=0))
    return np.maximum(np.max(np.maximum(1.5 * d / velocity, np.sqrt(6 * d / acceleration)), axis=1), 1e-9)


def sample_polyline(
    path: np.ndarray, velocity: np.ndarray, acceleration: np.ndarray, max_step: float
) -> tuple[np.ndarray, np.ndarray]:
    """``(states (K, dof), times (K,))``: ``path``'s vertices and states at most ``max_step`` rad apart
    between them (``robots.motion.densify``), stamped by the per-segment cubic above."""
    if len(path) == 1:
        return path.copy(), np.zeros(1)
    T = segment_durations(path, velocity, acceleration)
    states, seg = densify(path, max_step)
    L = np.linalg.norm(np.diff(path, axis=0), axis=1)[seg]
    frac = np.where(L > 0, np.linalg.norm(states - path[seg], axis=1) / np.where(L > 0, L, 1.0), 1.0)  # arc fraction
    frac[0] = 0.0
    start = np.concatenate([[0.0], np.cumsum(T)[:-1]])[seg]
    times = start + T[seg] * _cubic_inverse(np.clip(frac, 0.0, 1.0))
    times[0] = 0.0  # the closed form gives ~1e-16 at 0
    return states, times


def _cubic_inverse(s: np.ndarray) -> np.ndarray:
    """``u`` in [0, 1] with ``3u^2 - 2u^3 = s``: the closed form of the monotone root."""
    return 0.5 - np.sin(np.arcsin(np.clip(1 - 2 * s, -1, 1)) / 3)
