"""Eq. 4 over a point set, with certified culling (docs/query.md).

Per point the value is ``v_i = eq3(d_s_hat, max(d_hat(q, p_i), LB_i))``: the network's own self term
``d_s_hat = d_hat(q, virtual point)`` closes eq. 3, and the certified lower bound ``LB_i`` of the true
``d_c`` (culling.py) corrects predictions below it. True values obey both, so both only move the
network toward the truth. Consequences, applied in every mode:
- a point inside a base-fixed sphere: ``-cap`` (collides everywhere);
- a point outside the workspace bounds, or with ``LB > 0`` and ``LB > d_s_hat + margin``:
  ``v_i = d_s_hat`` exactly (``max(., LB) > d_s_hat``); the self term decides (``index = -1``).
Culling (``cull=True``) additionally skips points with ``LB > max(u, 0) + margin``, where ``u`` is the smallest
value among the points of smallest LB: their value is ``>= LB > u``, so they can be neither the
minimum nor negative. With the LB correction this is exact for any margin >= 0 (tested: culled ==
full); the margin (default 0) only widens the set evaluated.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from .fast_net import FastNet

SELF = -1  # index reported when the self term (self-collision / joint limits) decides


@dataclass(frozen=True)
class FieldQuery:
    """``distance (B,)``, ``gradient (B, dof)`` (joint units; None without grad), ``index (B,)`` of the
    deciding point (-1: the self term), ``evaluated`` = network evaluations spent (culling statistics)."""

    distance: object
    gradient: object
    index: object
    evaluated: int


def eq3(d_s: torch.Tensor, d_c: torch.Tensor) -> torch.Tensor:
    both = (d_s < 0) & (d_c < 0)
    return torch.where(both, torch.maximum(d_s, d_c), torch.minimum(d_s, d_c))


def pair_points(points: torch.Tensor, b_idx: torch.Tensor, p_idx: torch.Tensor) -> torch.Tensor:
    """``points (1|B, N, dim)`` -> the points of the pairs ``(b_idx, p_idx)``."""
    return points[b_idx if points.shape[0] > 1 else torch.zeros_like(b_idx), p_idx]


def pair_values(net: FastNet, fq, points, d_s, lb, b_idx, p_idx, chunk: int = 16384) -> torch.Tensor:
    """``eq3(d_s, max(d_hat, LB))`` for the pairs: the certified bound only corrects the network
    toward the truth (the true d_c is >= LB), and it makes culling exact."""
    out = d_s.new_empty(b_idx.numel())
    for s in range(0, b_idx.numel(), chunk):
        b, i = b_idx[s : s + chunk], p_idx[s : s + chunk]
        # p features per pair: ~3 % of the trunk's cost, and only for points that are evaluated
        out[s : s + chunk] = net.trunk(fq[b] + net.p_features(pair_points(points, b, i)))
    lb_pairs = lb[b_idx, p_idx]
    # LB > 0: no sphere holds p, so d_c >= LB > 0; LB = 0 says nothing (p may be inside: d_c < 0)
    return eq3(d_s[b_idx], torch.where(lb_pairs > 0, torch.maximum(out, lb_pairs), out))


def composite(net: FastNet, fq, points, d_s, lb, far, fixed, cap: float, margin: float, cull: bool, first: int = 16):
    """Eq. 4 per configuration. ``fq (B, W)``, ``points (1|B, N, dim)``, ``d_s (B,)``,
    ``lb/far/fixed (B, N)``. Returns ``distance (B,)``, ``index (B,)``, ``evaluated``."""
    B, N = lb.shape
    dev = lb.device
    vals = torch.full((B, N), float("inf"), dtype=d_s.dtype, device=dev)  # inf = skipped (provably not deciding)
    todo = ~far & ~fixed
    if cull:
        k = min(first, N)
        key = torch.where(todo, lb, torch.full_like(lb, float("inf")))
        top = key.topk(k, dim=1, largest=False).indices
        sel = torch.zeros_like(todo)
        sel.scatter_(1, top, True)
        sel &= todo
        b, i = sel.nonzero(as_tuple=True)
        vals[b, i] = pair_values(net, fq, points, d_s, lb, b, i)
        u = torch.minimum(d_s, vals.amin(1))
        # skip only points with LB > max(u, 0) + margin: then d_c > 0, so their value is >= min(d_s, LB) > u
        keep = todo & ~sel & ((lb <= (u.clamp_min(0.0) + margin)[:, None]) | (d_s < 0)[:, None])
        evaluated = int(b.numel())
    else:
        keep, evaluated = todo, 0
    b, i = keep.nonzero(as_tuple=True)
    if b.numel():
        vals[b, i] = pair_values(net, fq, points, d_s, lb, b, i)
    evaluated += int(b.numel())
    vals = torch.where(far, d_s[:, None].expand(B, N), vals)
    vals = torch.where(fixed, torch.full_like(vals, -cap), vals)
    # eq. 4: max if every point is negative, else min. Skipped points (inf) are non-negative: they are
    # skipped only when d_s >= 0, and then their value is >= min(d_s, LB) >= 0
    all_neg = (vals < 0).all(1)
    v_min, i_min = vals.min(1)
    v_max, i_max = vals.max(1)
    dist = torch.where(all_neg, v_max, v_min)
    idx = torch.where(all_neg, i_max, i_min)
    # the self term decides wherever the value is d_s (far points, or eq. 3 chose d_s)
    idx = torch.where((dist == d_s) & ~torch.gather(fixed, 1, idx[:, None])[:, 0], torch.full_like(idx, SELF), idx)
    return dist, idx, evaluated
