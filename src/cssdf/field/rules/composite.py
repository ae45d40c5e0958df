"""How the terms combine (docs/query.md): eq. 3 per point with the certified bounds applied, eq. 4 over
the point set. The torch forms (``eq3``, ``rule_values``, ``reduce_eq4``) and their numba twins
(``rule_nb``, ``eq4_nb``) side by side.

Per point: ``eq3(d_s, clamp(raw, LB, UB))`` (``LB > 0``: no sphere near p, so ``d_c >= LB``; ``UB < 0``: a
sphere holds p, so ``d_c <= UB``; 0 says nothing), never below ``-cap`` (a sphere that barely moves gives a
UB far beyond the box; ``d_c >= -cap`` always), and exactly ``d_s`` where ``LB > d_s + margin`` (then
``d_c > d_s``). Over the set: the max if every value is negative, else the min; the index is ``SELF``
where the self term's value decides.

Truncation (``max_distance = tau``): the culling skips every point whose certified lower bound exceeds
``min(max(u, 0), tau) + margin`` (u the answer so far). A skipped point's value is ``>= min(d_s, LB)``, so
an answer ``a < tau`` over the rest is exact (``a <= d_s``), and ``a >= tau`` certifies that the exact
answer is ``>= tau`` too: it is reported as ``tau`` with index ``FAR`` and gradient 0.
"""

from __future__ import annotations

import numpy as np
import torch
from numba import njit

SELF = -1  # index reported when the self term (self-collision / joint limits) decides
FAR = -2  # index reported by a truncated query (max_distance) whose answer is certified >= max_distance


def eq3(d_s: torch.Tensor, d_c: torch.Tensor) -> torch.Tensor:
    both = (d_s < 0) & (d_c < 0)
    return torch.where(both, torch.maximum(d_s, d_c), torch.minimum(d_s, d_c))


def rule_values(
    d_s: torch.Tensor, raw: torch.Tensor, lb: torch.Tensor, ub: torch.Tensor, margin: float, cap: float
) -> torch.Tensor:
    """Per pair (all ``(M,)``): the value of the module doc from the network's (blended) ``raw``."""
    d_c = torch.where(lb > 0, torch.maximum(raw, lb), torch.where(ub < 0, torch.minimum(raw, ub), raw)).clamp_min(-cap)
    v = eq3(d_s, d_c)
    return torch.where((lb > 0) & (lb > d_s + margin), d_s, v)


def reduce_eq4(vals: torch.Tensor, d_s: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``vals (B, N)`` (inf: skipped, provably neither the minimum nor negative), ``d_s (B,)`` ->
    ``distance, index (B,)``."""
    all_neg = (vals < 0).all(1)
    v_min, i_min = vals.min(1)
    v_max, i_max = vals.max(1)
    dist = torch.where(all_neg, v_max, v_min)
    idx = torch.where(all_neg, i_max, i_min)
    return dist, torch.where(dist == d_s, torch.full_like(idx, SELF), idx)


@njit(cache=True, inline="always")
def rule_nb(d_s, raw, lb, ub, margin, neg_cap):  # pragma: no cover
    """``rule_values`` for one pair (``neg_cap = -cap`` in float32)."""
    if lb > 0 and lb > d_s + margin:
        return d_s
    d_c = max(max(raw, lb) if lb > 0 else (min(raw, ub) if ub < 0 else raw), neg_cap)
    if d_s < 0 and d_c < 0:
        return max(d_s, d_c)
    return min(d_s, d_c)


@njit(cache=True)
def eq4_nb(vals, d_s):  # pragma: no cover
    """``reduce_eq4`` for one configuration: ``(distance, index)``."""
    all_neg, vmin, imin, vmax, imax = True, np.float32(np.inf), -1, np.float32(-np.inf), -1
    for i in range(vals.shape[0]):
        v = vals[i]
        if not v < 0:
            all_neg = False
        if v < vmin:
            vmin, imin = v, i
        if v > vmax:
            vmax, imax = v, i
    dist, idx = (vmax, imax) if all_neg else (vmin, imin)
    if vals.shape[0] == 0 or dist == d_s:
        return d_s, SELF
    return dist, idx
