"""The torch query engine: eq. 3-4 over a point set with certified culling, on any device (docs/query.md).

Per point the value is ``v_i = eq3(d_s_hat, clamp(mix(d_hat(q, p_i), e_i), LB_i, UB_i))`` (``mix``: the
first-order blend near the robot, rules/first_order.py; replaced by the escape estimate,
rules/escape.py, where a sphere holds p and a free configuration was found): the network's own self
term ``d_s_hat = d_hat(q, virtual point)``, clamped into its certified interval (rules/self_bounds.py),
closes eq. 3, and the certified bounds of the true ``d_c`` (rules/culling.py: ``LB_i > 0`` when no sphere
is near p, ``UB_i < 0`` when a sphere holds it) correct the network wherever it leaves them (rules/composite.py).
True values obey all of them, so they only move the network toward the truth, and the sign of every
value is the sphere model's. Points outside the workspace or colliding everywhere are decided without the
network (rules/point_classes.py).

Culling (``cull=True``) skips points with ``LB > max(u, 0) + margin``, where ``u`` is the smallest value
among the ``FIRST_ROUND`` points of smallest coarse LB: their value is ``>= LB > u``, so they can be
neither the minimum nor negative. With the LB correction this is exact for any margin >= 0 (tested:
culled == full); the margin (default 0) only widens the set evaluated.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch

from ..network import FastNet
from ..rules.composite import FAR, SELF, reduce_eq4, rule_values
from ..rules.culling import FIRST_ROUND, CullingBounds
from ..rules.escape import Escape, EscapeSolver
from ..rules.first_order import Blend, blended_and_gradient, estimate
from ..rules.self_bounds import CLAMPED


def pair_points(points: torch.Tensor, b_idx: torch.Tensor, p_idx: torch.Tensor) -> torch.Tensor:
    """``points (1|B, N, dim)`` -> the points of the pairs ``(b_idx, p_idx)``."""
    return points[b_idx if points.shape[0] > 1 else torch.zeros_like(b_idx), p_idx]


@dataclass
class Seen:
    """Per evaluated pair (key ``b * N + i``): its value before the bounds (blend and escape applied)
    and, where the escape gave it, the escape's direction -- what the deciding pair's gradient needs,
    kept sparse instead of as ``(B, N)`` tensors."""

    keys: list = field(default_factory=list)
    values: list = field(default_factory=list)
    esc_keys: list = field(default_factory=list)
    esc_dirs: list = field(default_factory=list)

    def lookup(self, keys: torch.Tensor) -> torch.Tensor:
        """The values of pairs that were evaluated (every key must be)."""
        k, order = torch.cat(self.keys).sort()
        return torch.cat(self.values)[order][torch.searchsorted(k, keys)]

    def direction(self, keys: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``found (M,)``: the escape gave the pair's value; ``direction (found.sum(), dof)`` (None if
        no pair's was)."""
        k, order = (torch.cat(self.esc_keys) if self.esc_keys else keys[:0]).sort()
        if k.numel() == 0:  # no escape gave a value (batches append empty key sets too)
            return torch.zeros_like(keys, dtype=torch.bool), None
        pos = torch.searchsorted(k, keys).clamp_max(len(k) - 1)
        found = k[pos] == keys
        return found, torch.cat(self.esc_dirs)[order][pos[found]]


@dataclass
class Context:
    """What one query shares: the network, the configurations' features, sphere centres and points
    (built by ``TorchQuery.context``)."""

    net: FastNet
    bounds: CullingBounds
    fq: torch.Tensor  # (B, W) q part of the first layer
    fv: torch.Tensor  # (1, W) p part of the virtual point (the self term)
    centres: torch.Tensor  # (B, S, dim)
    speed: (
        torch.Tensor | None
    )  # (B, S_moving, 2): the moving spheres' speed bounds at q (rules/culling.py); None without points
    points: torch.Tensor  # (1|B, N, dim)
    margin: float
    cap: float
    max_distance: float  # rad: inf, or the truncation of rules/composite.py
    self_interval: tuple[torch.Tensor, torch.Tensor] | None = None  # (lo, hi) (B,): self_bounds.py
    blend: Blend = Blend()  # first_order.py; off unless the field sets it
    jacobians: torch.Tensor | None = None  # (B, S_moving, dim, dof), for the first-order estimate
    q: torch.Tensor | None = None  # (B, dof), for the escape estimate
    escape: Escape = Escape()  # escape.py; off unless the field sets it
    solver: EscapeSolver | None = None
    seen: Seen = field(default_factory=Seen)  # filled by point_values, read by the gradient
    self_term: bool = True  # False: eq. 4 over the points alone (every rule sees d_s = +inf)

    def key(self, b: torch.Tensor, i: torch.Tensor) -> torch.Tensor:
        return b * self.points.shape[1] + i


@dataclass
class Kept:
    """The first network pass: rows ``0..B-1`` are the self terms, row ``B + k`` the pair ``(b[k], i[k])``;
    ``raw`` its outputs and ``Z`` its pre-activations (None when not kept) for the deciding pair's gradient."""

    b: torch.Tensor
    i: torch.Tensor
    raw: torch.Tensor
    Z: torch.Tensor | None


KEEP_ROWS = 4096  # a first pass this large keeps no pre-activations (memory): the gradient recomputes


def pair_raw(ctx: Context, b_idx, p_idx, chunk: int = 16384) -> torch.Tensor:
    """The network at the pairs ``(b_idx, p_idx)``, chunked."""
    out = ctx.fq.new_empty(b_idx.numel())
    for s in range(0, b_idx.numel(), chunk):
        b, i = b_idx[s : s + chunk], p_idx[s : s + chunk]
        # p features per pair: ~3 % of the trunk's cost, and only for points that are evaluated
        out[s : s + chunk] = ctx.net.trunk(ctx.fq[b] + ctx.net.p_features(pair_points(ctx.points, b, i)))
    return out


def mixed(ctx: Context, b, i, raw: torch.Tensor, chunk: int = 4096) -> torch.Tensor:
    """The network's values at the pairs ``(b, i)`` blended with the first-order estimate (first_order.py)."""
    if not ctx.blend.on or b.numel() == 0:
        return raw
    e, x = raw.new_empty(b.numel()), raw.new_empty(b.numel())
    moving = ctx.bounds.moving
    for s in range(0, b.numel(), chunk):
        bb, ii = b[s : s + chunk], i[s : s + chunk]
        e[s : s + chunk], x[s : s + chunk] = estimate(
            ctx.jacobians[bb], ctx.centres[bb][:, moving], ctx.bounds.radius, pair_points(ctx.points, bb, ii)
        )
    return ctx.blend.mix(raw, e, x)


def estimated(ctx: Context, b, i, raw: torch.Tensor, held: torch.Tensor) -> torch.Tensor:
    """``mixed``, then the escape estimate wherever a sphere holds the point beyond GAP_TOL (``held``:
    ``UB < 0`` before ``refine``) and the escape found a free configuration (escape.py)."""
    v = mixed(ctx, b, i, raw)
    if not ctx.escape.on or b.numel() == 0:
        return v
    held = held.nonzero(as_tuple=True)[0]
    if held.numel() == 0:
        return v
    est, direction, found = ctx.solver(ctx.q[b[held]], pair_points(ctx.points, b[held], i[held]), ctx.escape)
    took = held[found]
    v = v.clone()
    v[took] = est[found].to(v)
    ctx.seen.esc_keys.append(ctx.key(b[took], i[took]))
    ctx.seen.esc_dirs.append(direction[found])
    return v


def _record(ctx: Context, b, i, v: torch.Tensor) -> torch.Tensor:
    ctx.seen.keys.append(ctx.key(b, i))
    ctx.seen.values.append(v)
    return v


def first_pass(ctx: Context, b, i, keep: bool) -> tuple[torch.Tensor, Kept]:
    """The self terms and the pairs ``(b, i)`` in one network pass -> ``d_s (B,)`` and the pass."""
    B = ctx.fq.shape[0]
    if keep and B + b.numel() <= KEEP_ROWS:
        z0 = ctx.fq + ctx.fv
        if b.numel():
            z0 = torch.cat([z0, ctx.fq[b] + ctx.net.p_features(pair_points(ctx.points, b, i))])
        raw, Z = ctx.net.trunk(z0, keep=True)
    else:
        raw, Z = (
            torch.cat([ctx.net.trunk(ctx.fq + ctx.fv), pair_raw(ctx, b, i)])
            if b.numel()
            else ctx.net.trunk(ctx.fq + ctx.fv),
            None,
        )
    d_s = raw[:B]
    if ctx.self_interval is not None:  # certified: the true d_s lies inside (self_bounds.py)
        d_s = torch.minimum(torch.maximum(d_s, ctx.self_interval[0]), ctx.self_interval[1])
    if not ctx.self_term:
        d_s = torch.full_like(d_s, float("inf"))
    return d_s, Kept(b, i, raw, Z)


def _evaluate(ctx: Context, vals: torch.Tensor, d_s: torch.Tensor, b, i, lb, ub) -> int:
    """Second-round pairs: rule 4 settles ``LB > d_s + margin`` without the network. Returns the number
    of network evaluations."""
    held = ub < 0
    lb, ub = ctx.bounds.refine(ctx.q, ctx.points, b, i, lb, ub, ctx.speed)
    far = (lb > 0) & (lb > d_s[b] + ctx.margin)
    vals[b[far], i[far]] = d_s[b[far]]
    ev = ~far
    if ev.any():
        b, i = b[ev], i[ev]
        v = _record(ctx, b, i, estimated(ctx, b, i, pair_raw(ctx, b, i), held[ev]))
        vals[b, i] = rule_values(d_s[b], v, lb[ev], ub[ev], ctx.margin, ctx.cap)
    return int(ev.sum())


def point_values(
    ctx: Context, outside, fixed, cull: bool, keep: bool = False, first: int = FIRST_ROUND
) -> tuple[torch.Tensor, torch.Tensor, int, Kept]:
    """``(B, N)`` values (inf = skipped: provably neither the minimum nor negative), ``d_s (B,)``, the
    number of network evaluations and the first pass. ``outside/fixed (1|B, N)``. ``keep``: keep the
    first pass's pre-activations for the gradient. ``cull=False`` evaluates every point that is not
    outside/fixed (for the points rule 4 settles, the rule gives exactly the same value)."""
    B, N = ctx.fq.shape[0], ctx.points.shape[1]
    todo = ~(outside | fixed).expand(B, N)
    coarse = ctx.bounds.coarse(ctx.centres, ctx.points, ctx.speed) if cull and N > first else None
    if coarse is None:
        sel = todo
    else:  # the points of smallest bound first: they bound the answer from above
        key = torch.where(todo, coarse, torch.full_like(coarse, float("inf")))
        sel = torch.zeros_like(todo).scatter_(1, key.topk(first, dim=1, largest=False).indices, True) & todo
    b, i = sel.nonzero(as_tuple=True)
    lb, ub = ctx.bounds.fine(ctx.centres, ctx.points, b, i, ctx.speed)
    held = ub < 0  # beyond GAP_TOL: the escape's pairs
    lb, ub = ctx.bounds.refine(ctx.q, ctx.points, b, i, lb, ub, ctx.speed)  # the shell decided in float64
    d_s, kept = first_pass(ctx, b, i, keep)
    vals = torch.where(outside, d_s[:, None], torch.full((B, N), float("inf"), device=d_s.device))
    # collides everywhere: d_c = -cap; eq. 3 then gives max(d_s, -cap) = d_s when d_s < 0
    vals = torch.where(fixed, torch.where(d_s < 0, d_s, -ctx.cap)[:, None], vals)
    v = _record(ctx, b, i, estimated(ctx, b, i, kept.raw[B:], held))
    vals[b, i] = rule_values(d_s[b], v, lb, ub, ctx.margin, ctx.cap)
    n = b.numel()
    if coarse is None:
        return vals, d_s, n, kept
    far = todo & ~sel & (coarse > 0) & (coarse > (d_s + ctx.margin)[:, None])  # the fine bound >= coarse
    vals = torch.where(far, d_s[:, None], vals)
    # skip points with LB > max(u, 0) + margin: then d_c > 0 and their value is >= min(d_s, LB) > u
    thr = torch.minimum(d_s, vals.amin(1)).clamp_min(0.0).clamp_max(ctx.max_distance) + ctx.margin
    neg = d_s < 0  # self-collision: eq. 4 may take the max branch, nothing is skipped
    b, i = (todo & ~sel & ~far & ((coarse <= thr[:, None]) | neg[:, None])).nonzero(as_tuple=True)
    if b.numel():
        lb, ub = ctx.bounds.fine(ctx.centres, ctx.points, b, i, ctx.speed)
        keep2 = (lb <= thr[b]) | neg[b]
        n += _evaluate(ctx, vals, d_s, b[keep2], i[keep2], lb[keep2], ub[keep2]) if keep2.any() else 0
    return vals, d_s, n, kept


def decider_rows(kept: Kept, idx: torch.Tensor) -> torch.Tensor:
    """``(B,)`` row of each configuration's deciding pair in the first pass (-1: not in it)."""
    B = idx.numel()
    rows = torch.where(idx == SELF, torch.arange(B, device=idx.device), torch.full_like(idx, -1))
    hit = (kept.i == idx[kept.b]).nonzero(as_tuple=True)[0]
    rows[kept.b[hit]] = B + hit
    return rows


class TorchQuery:
    """The torch engine bound to a field: reads the field's network, bounds, blend and escape at every
    call (so changes to them take effect), on the field's device."""

    def __init__(self, field) -> None:
        self.field = field

    def context(
        self, q32: torch.Tensor, pts: torch.Tensor, max_distance: float = float("inf"), self_term: bool = True
    ) -> tuple[Context, torch.Tensor, torch.Tensor]:
        """The shared query context and the masks ``outside`` and ``everywhere`` ``(1|B, N)``."""
        f = self.field
        robot = f.robot
        centres = robot.spheres_3d(q32)[..., : robot.workspace_dim]  # float32 in, float32 out
        J = (
            robot.sphere_jacobian(q32)[:, f.bounds.moving] if pts.shape[1] else None
        )  # the bounds' speeds and the blend's estimate
        ctx = Context(
            net=f.net,
            bounds=f.bounds,
            fq=f.net.q_features(q32),
            fv=f.virtual_features(),
            centres=centres,
            speed=f.bounds.speeds(J) if J is not None else None,
            points=pts,
            margin=f.margin,
            cap=f.cap,
            max_distance=max_distance,
            self_interval=f.self_bounds.interval(q32, centres),
            blend=f.blend,
            jacobians=J if f.blend.on else None,
            q=q32,
            escape=f.escape,
            solver=f.solver,
            self_term=self_term,
        )
        outside, everywhere = f.point_classes.masks(pts)
        return ctx, outside, everywhere

    def pointwise(self, q32: torch.Tensor, pts: torch.Tensor) -> torch.Tensor:
        """``(B, N)`` eq. 3 values, every point evaluated."""
        ctx, outside, everywhere = self.context(q32, pts)
        return point_values(ctx, outside, everywhere, cull=False)[0]

    def __call__(
        self,
        q32: torch.Tensor,
        pts: torch.Tensor,
        grad: bool,
        cull: bool,
        max_distance: float = float("inf"),
        self_term: bool = True,
    ):
        """Same contract as ``CompiledQuery.__call__`` (gradient None without ``grad``)."""
        B = q32.shape[0]
        ctx, outside, everywhere = self.context(q32, pts, max_distance, self_term)
        if pts.shape[1] == 0:
            d_s, kept = first_pass(ctx, q32.new_zeros(0, dtype=torch.long), q32.new_zeros(0, dtype=torch.long), grad)
            dist, idx, evaluated = d_s, torch.full((B,), SELF, dtype=torch.long, device=q32.device), B
        else:
            vals, d_s, evaluated, kept = point_values(ctx, outside, everywhere, cull, keep=grad)
            dist, idx = reduce_eq4(vals, d_s)
            evaluated += B
        none = torch.isinf(dist)  # only without the self term: no point can be met
        idx = torch.where(none, torch.full_like(idx, FAR), idx)
        g = self._gradient(ctx, q32, dist, idx, kept) if grad else None
        far = (dist >= max_distance) | none  # certified >= max_distance (rules/composite.py)
        if bool(far.any()):
            dist = torch.where(
                far, torch.full_like(dist, max_distance if max_distance < float("inf") else ctx.cap), dist
            )
            idx = torch.where(far, torch.full_like(idx, FAR), idx)
            g = None if g is None else torch.where(far[:, None], torch.zeros_like(g), g)
        return dist, idx, g, evaluated

    def _gradient(
        self, ctx: Context, q32: torch.Tensor, dist: torch.Tensor, idx: torch.Tensor, kept: Kept
    ) -> torch.Tensor:
        """``(B, dof)``: the derivative of each returned value — the network's at the deciding pair (from
        the first pass's kept pre-activations, else recomputed), a certified bound's where it moved the
        network (LB / UB of the deciding point, an end of the self term's interval), zero where a
        point colliding everywhere decides."""
        f = self.field
        B = q32.shape[0]
        rows = decider_rows(kept, idx) if kept.Z is not None else torch.full_like(idx, -1)
        if bool((rows >= 0).all()):
            raw, g = kept.raw[rows], f.net.backward(kept.Z, rows, q32)
        else:
            p_sel = f.virtual_point.expand(B, -1)
            if ctx.points.shape[1]:
                p_sel = torch.where(
                    (idx == SELF)[:, None],
                    p_sel,
                    pair_points(ctx.points, torch.arange(B, device=idx.device), idx.clamp_min(0)),
                )
            raw, g = f.net.distance_and_gradient(q32, p_sel)
        fixed_hit = (idx >= 0) & (dist == -f.cap)  # a point colliding everywhere decides: no gradient
        pair = (idx >= 0) & ~fixed_hit
        if pair.any():
            g, raw = self._pair_gradient(ctx, q32, idx, pair.nonzero(as_tuple=True)[0], g, raw)
        # the self term: where its interval moved the network (beyond float32 round-off of two evaluations)
        moved = ~fixed_hit & ((dist - raw).abs() > CLAMPED)
        own = moved & (idx == SELF)
        if own.any():
            g[own] = f.self_bounds.gradient(f.robot, q32[own], ctx.centres[own], dist[own]).to(g)
        return torch.where(fixed_hit[:, None], torch.zeros_like(g), g)

    def _pair_gradient(
        self, ctx: Context, q32: torch.Tensor, idx: torch.Tensor, rows: torch.Tensor, g: torch.Tensor, raw: torch.Tensor
    ):
        """Where a point decides (``rows``): the blend's exact gradient, the escape's direction where it
        gave the value, and a certified bound's where it decided (it moved the pair's first-pass value:
        the compiled kernel's test). Returns ``g`` and the network values as the blend/escape changed them."""
        f = self.field
        p = pair_points(ctx.points, rows, idx[rows])
        c = ctx.centres[rows]
        raw = raw.clone()
        if f.blend.on:  # rules/first_order.py
            v, gv, w = blended_and_gradient(f.robot, q32[rows], p, raw[rows], f.bounds.moving, f.blend)
            g[rows] = (gv + (1 - w[:, None]) * g[rows].double()).to(g)
            raw[rows] = v.to(raw)
        keys = ctx.key(rows, idx[rows])
        m = ctx.seen.lookup(keys)
        if f.escape.on:  # where the first pass's escape gave the value: its direction (rules/escape.py)
            found, direction = ctx.seen.direction(keys)
            if found.any():
                raw[rows[found]], g[rows[found]] = m[found].to(raw), direction.to(g)
        ar, zero = torch.arange(len(rows), device=p.device), torch.zeros(len(rows), dtype=torch.long, device=p.device)
        lb0, ub0 = f.bounds.fine(c, p[:, None], ar, zero, ctx.speed[rows])
        lb, ub = f.bounds.refine(q32[rows], p[:, None], ar, zero, lb0, ub0, ctx.speed[rows])
        shell = (lb0 == 0) & (ub0 == 0)  # the bound came from the float64 shell test (CullingBounds.refine)
        lifted = (lb > 0) & (lb > m)
        for sel, upper in ((lifted, False), ((ub < 0) & (ub < m) & ~lifted, True)):
            if sel.any():
                g[rows[sel]] = f.bounds.fine_gradient(
                    f.robot, q32[rows[sel]], c[sel], p[sel], upper, exact=shell[sel]
                ).to(g)
        return g, raw
