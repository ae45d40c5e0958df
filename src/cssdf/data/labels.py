"""Labelling sampled (q, p) pairs: ``exact`` (the oracle, default) or ``paper`` (nearest sample + bisection).

``paper`` follows the paper: the nearest opposite-class sample (same point: the sample's group, plus for
external points the hashed configurations whose sphere holds p), bisection on the segment to the
boundary, ``d = +-|q - q_b|`` and ``grad = (q - q_b) / d``. It overestimates |d| wherever the nearest
sample is not in the direction of the nearest boundary; ``exact`` has no such error.
"""

from __future__ import annotations

import numpy as np

from ..groundtruth._drivers import hash_nearest_colliding
from ..groundtruth.oracle import Oracle
from ..groundtruth.spatial_hash import SpatialHash
from ..robots.robot import Robot
from .sampling import SamplingConfig, bisect, nearest_opposite

LABELS = ("exact", "paper")


def label_exact(oracle: Oracle, q: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    d, grad, _, _ = oracle.composite(q, p)
    return d, grad


def _hash_nearest_colliding(h: SpatialHash, robot: Robot, q: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Per sample, the nearest hashed configuration in which some sphere holds p (NaN row if none)."""
    p3 = np.ascontiguousarray(np.pad(p, ((0, 0), (0, 3 - p.shape[1]))), dtype=np.float64)
    idx = np.empty(len(q), dtype=np.int64)
    hash_nearest_colliding(
        np.ascontiguousarray(q, dtype=np.float64), p3, robot.sphere_radius.double().numpy(), h.kernel_arrays(), idx
    )
    out = np.full_like(q, np.nan, dtype=np.float64)
    out[idx >= 0] = h.configurations[idx[idx >= 0]]
    return out


def label_paper(robot: Robot, q, p, group, label, cfg: SamplingConfig, cap: float, spatial_hash: SpatialHash | None):
    nn = nearest_opposite(q, group, label, cfg.knn)
    other = np.where((nn >= 0)[:, None], q[np.maximum(nn, 0)], np.nan)
    if spatial_hash is not None:
        free_ext = (~label) & (group >= 0)
        idx = np.flatnonzero(free_ext)
        cand = _hash_nearest_colliding(spatial_hash, robot, q[idx], p[idx])
        cur = np.linalg.norm(other[idx] - q[idx], axis=1)
        new = np.linalg.norm(cand - q[idx], axis=1)
        better = np.isfinite(new) & ~(cur <= new)
        other[idx[better]] = cand[better]
    ok = np.isfinite(other).all(1)
    d = np.where(label, -cap, cap).astype(np.float64)
    grad = np.zeros_like(q)
    if ok.any():
        i = np.flatnonzero(ok)
        q_in = np.where(label[i, None], q[i], other[i])
        q_out = np.where(label[i, None], other[i], q[i])
        a, b = bisect(robot, q_in, q_out, p[i], cfg.bisection_steps)
        qb = 0.5 * (a + b)
        dist = np.linalg.norm(q[i] - qb, axis=1)
        d[i] = np.where(label[i], -dist, dist)
        safe = dist > 1e-12
        grad[i[safe]] = (q[i[safe]] - qb[safe]) / d[i[safe], None]
    return d, grad
