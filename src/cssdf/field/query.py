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


@dataclass
class Context:
    """What one query shares: the network, the configurations' features and self term, the points."""

    net: FastNet
    bounds: object  # CullingBounds
    fq: torch.Tensor  # (B, W)
    d_s: torch.Tensor  # (B,)
    centres: torch.Tensor  # (B, S, dim)
    points: torch.Tensor  # (1|B, N, dim)
    margin: float
    cap: float


def pair_values(ctx: Context, b_idx, p_idx, lb, chunk: int = 16384) -> torch.Tensor:
    """``eq3(d_s, max(d_hat, LB))`` for the pairs (``LB > 0``; otherwise the raw network): the certified
    bound only corrects the network toward the truth (the true d_c is >= LB), and it makes culling exact."""
    out = ctx.d_s.new_empty(b_idx.numel())
    for s in range(0, b_idx.numel(), chunk):
        b, i = b_idx[s : s + chunk], p_idx[s : s + chunk]
        # p features per pair: ~3 % of the trunk's cost, and only for points that are evaluated
        out[s : s + chunk] = ctx.net.trunk(ctx.fq[b] + ctx.net.p_features(pair_points(ctx.points, b, i)))
    # LB > 0: no sphere holds p, so d_c >= LB > 0; LB = 0 says nothing (p may be inside: d_c < 0)
    return eq3(ctx.d_s[b_idx], torch.where(lb > 0, torch.maximum(out, lb), out))


def _evaluate(ctx: Context, vals: torch.Tensor, b, i, lb) -> int:
    """Writes the pairs' values into ``vals``; pairs with ``LB > 0`` and ``LB > d_s + margin`` get
    ``d_s`` without the network (rule 4). Returns the number of network evaluations."""
    far = (lb > 0) & (lb > ctx.d_s[b] + ctx.margin)
    vals[b[far], i[far]] = ctx.d_s[b[far]]
    ev = ~far
    if ev.any():
        vals[b[ev], i[ev]] = pair_values(ctx, b[ev], i[ev], lb[ev])
    return int(ev.sum())


def point_values(ctx: Context, coarse, outside, fixed, cull: bool, first: int = 16) -> tuple[torch.Tensor, int]:
    """``(B, N)`` values (inf = skipped: provably neither the minimum nor negative) and the number of
    network evaluations. ``coarse (B, N)`` is the per-link bound, ``outside/fixed (1|B, N)``."""
    B, N = coarse.shape
    d_s, margin = ctx.d_s, ctx.margin
    fixed = fixed.expand(B, N)
    far = (outside.expand(B, N) | ((coarse > 0) & (coarse > (d_s + margin)[:, None]))) & ~fixed  # fine >= coarse
    vals = torch.where(far, d_s[:, None].expand(B, N), torch.full_like(coarse, float("inf")))
    # inside a base-fixed sphere d_c = -cap; eq. 3 then gives max(d_s, -cap) = d_s when d_s < 0
    vals = torch.where(fixed, torch.where(d_s < 0, d_s, -ctx.cap)[:, None].expand(B, N), vals)
    todo = ~far & ~fixed
    if not cull:
        # no shortcut at all: every point that is not outside/fixed goes through the network; for the
        # points rule 4 would settle, eq3(d_s, max(raw, LB)) is exactly d_s, so the answer is the same
        b, i = (~fixed & ~outside.expand(B, N)).nonzero(as_tuple=True)
        if b.numel():
            vals[b, i] = pair_values(ctx, b, i, ctx.bounds.fine(ctx.centres, ctx.points, b, i))
        return vals, int(b.numel())
    if N <= first:
        b, i = todo.nonzero(as_tuple=True)
        return vals, (_evaluate(ctx, vals, b, i, ctx.bounds.fine(ctx.centres, ctx.points, b, i)) if b.numel() else 0)
    key = torch.where(todo, coarse, torch.full_like(coarse, float("inf")))
    sel = torch.zeros_like(todo).scatter_(1, key.topk(first, dim=1, largest=False).indices, True) & todo
    b, i = sel.nonzero(as_tuple=True)
    n = _evaluate(ctx, vals, b, i, ctx.bounds.fine(ctx.centres, ctx.points, b, i)) if b.numel() else 0
    # skip points with LB > max(u, 0) + margin: then d_c > 0 and their value is >= min(d_s, LB) > u
    thr = torch.minimum(d_s, vals.amin(1)).clamp_min(0.0) + margin
    neg = d_s < 0  # self-collision: eq. 4 may take the max branch, nothing is skipped
    b, i = (todo & ~sel & ((coarse <= thr[:, None]) | neg[:, None])).nonzero(as_tuple=True)
    if b.numel():
        lb = ctx.bounds.fine(ctx.centres, ctx.points, b, i)
        keep = (lb <= thr[b]) | neg[b]
        n += _evaluate(ctx, vals, b[keep], i[keep], lb[keep]) if keep.any() else 0
    return vals, n


def reduce_eq4(vals: torch.Tensor, d_s: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Eq. 4: max if every point is negative, else min (skipped points, inf, are non-negative: they are
    skipped only when d_s >= 0). ``index = -1`` wherever the value is the self term's."""
    all_neg = (vals < 0).all(1)
    v_min, i_min = vals.min(1)
    v_max, i_max = vals.max(1)
    dist = torch.where(all_neg, v_max, v_min)
    idx = torch.where(all_neg, i_max, i_min)
    return dist, torch.where(dist == d_s, torch.full_like(idx, SELF), idx)
