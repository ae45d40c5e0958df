"""``DistanceField.minima``: a cloud's separated minima near a configuration, for a controller that keeps
a row for each (control/barrier.py).

Minimum j of configuration b is the deciding point of the cloud alone (``query(..., self_term=False)``,
truncated at ``max_distance``) once every point within ``separation`` (m) of ``away[b]`` and of the
minima already taken is left out; ``FAR`` (the truncation as its distance, gradient 0) once none is left
within the truncation. "Deciding" is the smallest value of the points left (ties to the lower index):
eq. 4's all-negative branch, the largest, never applies here, because the points left out stand for
themselves.

Two engines, one rule: the compiled kernel (engines/minima_kernel.py: every network row at most once per
configuration) and, on every other device or engine, ``masked_minima``: one query per minimum over the
cloud with the left-out points replaced by the reach filter's sentinel. Both run on the reach filter's
selection (``DistanceField.candidates``). Tested against each other (tests/field/test_minima.py).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from .._arrays import as_tensor, check_count, check_number
from ..errors import NonFiniteInputError, ShapeError
from .result import FAR, Minima


def _left_out(rows: np.ndarray, centre: np.ndarray, sep2: float) -> np.ndarray:
    """``rows (K, M, dim)``, ``centre (K, dim)`` -> ``(K, M)``: within the separation (float64 distances,
    as the kernel's ``_leave_out``)."""
    d = rows.astype(np.float64) - centre.astype(np.float32).astype(np.float64)[:, None, :]
    return np.einsum("kmd,kmd->km", d, d) < sep2


def masked_minima(
    field,
    q32: torch.Tensor,
    rows: np.ndarray,
    away: np.ndarray,
    sep2: float,
    count: int,
    tau: float,
    grad: bool,
    sentinel: np.ndarray,
):
    """The twin of the compiled kernel: ``count`` queries of the masked cloud. ``rows (1|B, M, dim)``
    float32 -> ``dist, idx (B, count)``, ``grad (B, count, dof)`` (indices into ``rows``)."""
    B, dof = q32.shape
    x = q32.numpy()
    rows = np.broadcast_to(rows, (B, *rows.shape[1:]))
    # one sentinel column: a point that stands for itself, so eq. 4 never takes its all-negative branch
    padded = np.concatenate([rows, np.broadcast_to(sentinel, (B, 1, rows.shape[2]))], axis=1).astype(np.float32)
    dist, idx = np.full((B, count), np.float32(tau)), np.full((B, count), FAR, dtype=np.int64)
    g = np.zeros((B, count, dof), np.float32)
    hidden = np.zeros(padded.shape[:2], bool)
    live, centre = np.arange(B), np.asarray(away, np.float32)
    for j in range(count):
        hidden[live] |= _left_out(padded[live], centre, sep2)
        hidden[:, -1] = False
        masked = np.where(hidden[live, :, None], sentinel, padded[live]).astype(np.float32)
        r = field.query(x[live], masked, grad=grad, max_distance=tau, self_term=False)
        i = np.asarray(r.index)
        ok = i >= 0
        live, i = live[ok], i[ok]
        if live.size == 0:
            break
        dist[live, j] = np.asarray(r.distance, np.float32)[ok]
        idx[live, j] = i
        if grad:
            g[live, j] = np.asarray(r.gradient, np.float32)[ok]
        centre = padded[live, i]
    return dist, idx, g


def separated_minima(
    field, q: Any, points: Any, away: Any, separation: float, count: int, max_distance: float | None, grad: bool = True
) -> Minima:
    """``q (B, dof)``, ``points (N, dim)`` one cloud, ``away (B, dim)`` -> ``Minima`` (numpy, float32)."""
    check_count("count", count, 0)
    check_number("separation", separation, True, "m")
    qt, pts, tau = field._one_cloud(q, points, max_distance, "minima")
    B, dof, dim = qt.shape[0], field.robot.dof, field.robot.workspace_dim
    a, _ = as_tensor(away, "away")
    a = a.detach().cpu().numpy().astype(np.float32)
    if a.shape != (B, dim):
        raise ShapeError(f"away must have shape ({B}, {dim}), one point per configuration, got {a.shape}")
    if not np.isfinite(a).all():
        raise NonFiniteInputError("away holds NaN or inf")
    dist = np.full((B, count), np.float32(tau))
    idx = np.full((B, count), FAR, dtype=np.int64)
    g = np.zeros((B, count, dof), np.float32)
    if count == 0 or B == 0 or pts.shape[1] == 0:
        return Minima(dist, g if grad else None, idx)
    q32 = qt.float()
    reached = field._reached(q32, pts, True, tau)
    rows = pts.numpy() if reached is None else reached.points
    sep2 = float(separation) ** 2
    if field._compiled_for(B, rows.shape[1], True, tau):
        rows_t = torch.from_numpy(np.ascontiguousarray(rows))
        dist, idx, g, _ = field._compiled_engine().minima(q32, rows_t, a, separation, count, tau, grad)
    else:
        dist, idx, g = masked_minima(field, q32, rows, a, sep2, count, tau, grad, field._sentinel())
    if reached is not None:
        idx = np.stack([reached.cloud_index(idx[:, j]) for j in range(count)], axis=1)
    return Minima(dist, g if grad else None, idx)
