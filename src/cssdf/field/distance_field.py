"""``DistanceField``: a trained CSSDF-Net bound to its robot — eq. 3 per point, eq. 4 per point set.

Exact rules shared by every query (docs/query.md):
- a point outside the robot's certified workspace bounds, or one whose certified C-space lower bound
  ``LB`` exceeds the self term, cannot be touched before the self term is met: its value is the self
  term ``d_s_hat = d_hat(q, virtual point)``;
- a point that collides in every configuration (inside a root-link sphere for every root-joint angle,
  and with ``fixed_links=True`` inside a sphere of a link no joint moves: groundtruth/everywhere.py):
  ``d_c = -cap``, so its value is ``-cap`` (or ``d_s_hat`` when that is negative: eq. 3 takes the max
  of two negatives);
- every other point: ``eq3(d_s_hat, clamp(d_hat(q, p), LB, UB))`` (the true d_c is >= LB > 0 when no
  sphere is near p, <= UB < 0 when one holds it);
- ``d_s_hat`` itself is clamped into the certified interval of the self term (self_bounds.py).
The bounds make the sign of every answer the sphere model's own (docs/query.md, "Certified signs").
"""

from __future__ import annotations

from typing import Any

import torch

from .._arrays import as_configurations, as_tensor, check_finite
from ..errors import InvalidInputError, PointDimensionError, ShapeError
from ..net.model import CSSDFNet
from .culling import CullingBounds
from .escape import Escape, EscapeSolver
from ..groundtruth.everywhere import Everywhere, FixedLinkSpheres
from .fast_net import FastNet
from .first_order import Blend, blended_and_gradient
from .self_bounds import SelfBounds
from .query import SELF, Context, FieldQuery, Kept, decider_rows, first_pass, pair_points, point_values, reduce_eq4

ENGINES = ("auto", "compiled", "torch")
# engine "auto" on the CPU: torch's batched matrix products beat the compiled kernel's per-row loops
# for an unculled query of many pairs and for batches of many configurations against clouds of up to
# ~2e4 points (measured: 64 x 1e3 points 12.6 vs 14.6 ms, 64 x 2e4 equal, 64 x 7e4 1.39 vs 1.18 s)
AUTO_TORCH_PAIRS = 4096
AUTO_TORCH_BATCH = 48
AUTO_TORCH_BATCH_POINTS = 20_000
# pairs per block of pointwise(): its temporaries (bounds per pair and sphere, network activations) stay
# well under 1 GB (tests/field/test_pointwise.py) and the per-block overhead is < 2 % of the block's time
POINTWISE_PAIRS = 32_768
DEFAULT_MARGIN = 0.0  # rad: extra allowance in the culling rules; exactness does not need one (docs/query.md)


class DistanceField:
    def __init__(self, model: CSSDFNet, robot, meta: dict | None = None, margin: float | None = None, engine: str = "auto") -> None:
        if model.cfg.dof != robot.dof or model.cfg.dim != robot.workspace_dim:
            raise InvalidInputError(f"model has dof {model.cfg.dof}, dim {model.cfg.dim}; robot '{robot.name}' has dof {robot.dof}, dim {robot.workspace_dim}")
        self.model = model.eval()
        self.robot = robot
        self.meta = meta or {}
        self.margin = float(margin if margin is not None else self.meta.get("query_margin", DEFAULT_MARGIN))
        self.net = FastNet(self.model)
        self.bounds = CullingBounds(robot)
        lo, hi = robot.workspace_bounds
        self._p_lower, self._p_upper = lo.float(), hi.float()
        self.virtual_point = torch.tensor(robot.cspace.virtual_point, dtype=torch.float32)
        self.cap = robot.cspace.cap
        self._device = torch.device("cpu")
        self.fixed_links = False  # builds self.everywhere: points that collide in every configuration (rule 1)
        self.fixed_link_spheres = FixedLinkSpheres(robot)  # to count the points set aside (the mount)
        self.self_bounds = SelfBounds(robot, self.cap)  # the certified interval of the self term
        self.blend = Blend.from_meta(self.meta)  # first-order estimate near the robot (first_order.py)
        self.escape = Escape.from_meta(self.meta)  # escape estimate where a sphere holds p (escape.py)
        self.solver = EscapeSolver(robot, self.bounds.moving)
        self.engine = engine  # "auto": the compiled kernel on the CPU, torch elsewhere (docs/query.md)

    @property
    def engine(self) -> str:
        return self._engine

    @engine.setter
    def engine(self, value: str) -> None:
        if value not in ENGINES:
            raise InvalidInputError(f"unknown engine '{value}'; valid: {', '.join(ENGINES)}")
        if value == "compiled" and self._device.type != "cpu":
            raise InvalidInputError(f"the compiled engine runs on the CPU; the field is on {self._device}")
        self._engine = value

    @property
    def fixed_links(self) -> bool:
        """Whether obstacle points are checked against the links no joint moves (the base link and links
        fixed to it). False (default): they are the robot's mount, like MoveIt's allowed-collision
        entries for the mounting; a stand or table under the base is not a collision, and
        ``FieldQuery.set_aside`` counts the points those links hold. True: such a point collides in
        every configuration (``-cap``)."""
        return self._fixed_links

    @fixed_links.setter
    def fixed_links(self, value: bool) -> None:
        if not isinstance(value, bool):
            raise InvalidInputError(f"fixed_links must be True or False, got {value!r}")
        self._fixed_links = value
        self.everywhere = Everywhere(self.robot, fixed_links=value).to(self._device)
        self._compiled = None  # the compiled engine packs the rule's arrays: repacked at the next query

    @property
    def dtype(self) -> torch.dtype:
        return torch.float32

    @property
    def device(self) -> torch.device:
        return self._device

    def to(self, device: str | torch.device) -> "DistanceField":
        device = torch.device(device)
        if device.type != "cpu" and self._engine == "compiled":
            raise InvalidInputError(f"the compiled engine runs on the CPU; set field.engine = 'auto' or 'torch' before .to({device})")
        self.model.to(device)
        self.net.to(device)
        self.bounds.to(device)
        for name in ("_p_lower", "_p_upper", "virtual_point"):
            setattr(self, name, getattr(self, name).to(device))
        self.everywhere.to(device)
        self.fixed_link_spheres.to(device)
        self.self_bounds.to(device)
        self._device = device
        return self

    # --------------------------------------------------------------- validation
    def _configurations(self, q: Any):
        qt, kind = as_configurations(q, self.robot.dof)
        if qt.device != self._device:
            raise InvalidInputError(f"q is on {qt.device}, the field on {self._device}: move one with .to()")
        return qt, kind

    def _points(self, points: Any, batch: int) -> torch.Tensor | None:
        """``(N, dim)`` or ``(B, N, dim)`` -> ``(1 or B, N, dim)`` float32; None for no points."""
        if points is None:
            return None
        t, _ = as_tensor(points, "points")
        dim = self.robot.workspace_dim
        if t.ndim not in (2, 3):
            raise ShapeError(f"points must have shape (N, {dim}) or (B, N, {dim}), got {tuple(t.shape)}")
        if t.shape[-1] != dim:
            raise PointDimensionError(f"points are {t.shape[-1]}-D, the robot's workspace is {dim}-D")
        if t.ndim == 3 and t.shape[0] != batch:
            raise ShapeError(f"points has {t.shape[0]} point sets for {batch} configurations")
        if t.device != self._device:
            raise InvalidInputError(f"points are on {t.device}, the field on {self._device}: move one with .to()")
        check_finite(t, "points")
        return (t[None] if t.ndim == 2 else t).float()

    # ------------------------------------------------------------------ pieces
    def _virtual_features(self) -> torch.Tensor:
        if getattr(self, "_fv", None) is None or self._fv.device != self._device:
            self._fv = self.net.p_features(self.virtual_point[None])  # q-independent: once per field/device
        return self._fv

    def _context(self, q32: torch.Tensor, pts: torch.Tensor):
        """The shared query context and the masks ``outside`` and ``fixed`` ``(1|B, N)``."""
        centres = self.robot.spheres_3d(q32)[..., : self.robot.workspace_dim]  # float32 in, float32 out
        J = self.robot._sphere_jacobian(q32)[:, self.bounds.moving] if self.blend.on and pts.shape[1] else None
        ctx = Context(self.net, self.bounds, self.net.q_features(q32), self._virtual_features(), centres, pts, self.margin, self.cap,
                      self.self_bounds.interval(q32, centres), self.blend, J, q32, self.escape, self.solver)
        outside = ((pts < self._p_lower) | (pts > self._p_upper)).any(-1)
        return ctx, outside, self.everywhere.mask(pts)

    # ------------------------------------------------------------------ queries
    @torch.no_grad()
    def pointwise(self, q: Any, points: Any) -> Any:
        """``q (dof,) | (B, dof)``, ``points (N, dim) | (B, N, dim)`` -> ``d (B, N)`` (eq. 3, radians).

        Blocks of at most ``POINTWISE_PAIRS`` (configuration, point) pairs: the memory is bounded
        whatever the input and the time linear in ``B * N``."""
        qt, kind = self._configurations(q)
        pts = self._points(points, qt.shape[0])
        q32 = qt.float()
        B, N = q32.shape[0], pts.shape[1]
        out = q32.new_empty(B, N)
        cols = max(1, min(N, POINTWISE_PAIRS))
        rows = max(1, POINTWISE_PAIRS // cols)
        for b0 in range(0, B, rows):
            for i0 in range(0, N, cols):
                pb = pts[:, i0 : i0 + cols] if pts.shape[0] == 1 else pts[b0 : b0 + rows, i0 : i0 + cols]
                ctx, outside, fixed = self._context(q32[b0 : b0 + rows], pb)
                out[b0 : b0 + rows, i0 : i0 + cols] = point_values(ctx, outside, fixed, cull=False)[0]
        return kind.out(out.to(qt.dtype))

    @torch.no_grad()
    def query(self, q: Any, points: Any = None, grad: bool = True, cull: bool = True) -> FieldQuery:
        """Eq. 4 over ``points`` (``None`` or empty: the self term only).

        ``q (dof,) | (B, dof)``; ``points (N, dim) | (B, N, dim)``. Returns ``distance (B,)``,
        ``gradient (B, dof)`` in joint units (None if ``grad=False``) and ``index (B,)`` of the deciding
        point (-1: self-collision / joint limits decide). ``cull=False`` sends every point through the
        network (same answer, the baseline of the latency table).
        """
        qt, kind = self._configurations(q)
        pts = self._points(points, qt.shape[0])
        q32 = qt.float()
        B = q32.shape[0]
        if pts is None:
            pts = q32.new_zeros(1, 0, self.robot.workspace_dim)  # no points: the self term only
        if self._compiled_for(B, pts.shape[1], cull):
            dist, idx, gradient, evaluated = self._query_compiled(q32, pts, grad, cull)
        else:
            dist, idx, gradient, evaluated = self._query_torch(q32, pts, grad, cull)
        gradient = kind.out(gradient.to(qt.dtype)) if grad else None
        set_aside = 0 if self._fixed_links else self.fixed_link_spheres.count(pts)
        return FieldQuery(distance=kind.out(dist.to(qt.dtype)), gradient=gradient, index=kind.out(idx), evaluated=evaluated, set_aside=set_aside)

    def _query_torch(self, q32: torch.Tensor, pts: torch.Tensor, grad: bool, cull: bool):
        B = q32.shape[0]
        if pts.shape[1] == 0:
            ctx, _, _ = self._context(q32, pts)
            d_s, kept = first_pass(ctx, q32.new_zeros(0, dtype=torch.long), q32.new_zeros(0, dtype=torch.long), grad)
            dist, idx, evaluated = d_s, torch.full((B,), SELF, dtype=torch.long, device=q32.device), B
        else:
            ctx, outside, fixed = self._context(q32, pts)
            vals, d_s, evaluated, kept = point_values(ctx, outside, fixed, cull, keep=grad)
            dist, idx = reduce_eq4(vals, d_s)
            evaluated += B
        return dist, idx, self._gradient(ctx, q32, dist, idx, kept) if grad else None, evaluated

    def warmup(self, quiet: bool = False) -> float:
        """Compile (or load from numba's on-disk cache) the CPU kernels the queries use, now instead of in
        the first query: about 40 s once after installing, well under a second afterwards. One line is
        printed unless ``quiet``; returns the seconds spent. On another device there is nothing to do."""
        import time

        if self._device.type != "cpu":
            return 0.0
        if not quiet:
            print("cssdf: preparing the field's compiled CPU kernels (about 40 s on first use after installing, then cached)", flush=True)
        t0 = time.perf_counter()
        robot = self.robot
        held = self.robot.spheres(robot.home[None])[0, self.bounds.moving[-1], : robot.workspace_dim]  # inside a sphere
        pts = torch.stack([held, self._p_upper - 1e-3])[None]
        q = robot.home[None].float()
        self._query_compiled(q, pts, True, True)  # one configuration: the serial path, the escape, the gradient
        self._query_compiled(q.repeat(8, 1), pts, True, True)  # a batch: the threaded path
        dt = time.perf_counter() - t0
        if not quiet:
            print(f"cssdf: kernels ready ({dt:.1f} s)", flush=True)
        return dt

    def _compiled_for(self, batch: int, points: int, cull: bool) -> bool:
        if self._device.type != "cpu" or self._engine == "torch":
            return False
        if self._engine == "compiled":
            return True
        if not cull and batch * points > AUTO_TORCH_PAIRS:
            return False
        # the first-order blend costs the torch path a Jacobian per configuration and a backward pass
        # (measured, 64 x 1e3 points with the gradient: torch 33.5 ms, compiled 15.4 ms): compiled
        return self.blend.on or batch < AUTO_TORCH_BATCH or points > AUTO_TORCH_BATCH_POINTS

    def _query_compiled(self, q32: torch.Tensor, pts: torch.Tensor, grad: bool, cull: bool):
        if self._compiled is None:
            from .compiled import CompiledQuery  # numba compiles (or loads its cache) on first use

            self._compiled = CompiledQuery(self)
        return self._compiled(q32, pts, self.margin, self.cap, cull, grad)

    def _gradient(self, ctx: Context, q32: torch.Tensor, dist: torch.Tensor, idx: torch.Tensor, kept: Kept) -> torch.Tensor:
        """``(B, dof)``: the derivative of each returned value — the network's at the deciding pair (from
        the first pass's kept pre-activations, else recomputed), a certified bound's where it moved the
        network (LB / UB of the deciding point, an end of the self term's interval), zero where a
        base-fixed point decides."""
        B = q32.shape[0]
        rows = decider_rows(kept, idx) if kept.Z is not None else torch.full_like(idx, -1)
        if bool((rows >= 0).all()):
            raw, g = kept.raw[rows], self.net.backward(kept.Z, rows, q32)
        else:
            p_sel = self.virtual_point.expand(B, -1)
            if ctx.points.shape[1]:
                p_sel = torch.where((idx == SELF)[:, None], p_sel, pair_points(ctx.points, torch.arange(B, device=idx.device), idx.clamp_min(0)))
            raw, g = self.net.distance_and_gradient(q32, p_sel)
        fixed_hit = (idx >= 0) & (dist == -self.cap)  # a base-fixed point decides: no gradient
        pair = (idx >= 0) & ~fixed_hit
        if pair.any():
            g, raw = self._pair_gradient(ctx, q32, idx, pair.nonzero(as_tuple=True)[0], g, raw)
        # the self term: where its interval moved the network (beyond float32 round-off of two evaluations)
        moved = ~fixed_hit & ((dist - raw).abs() > 1e-5)
        own = moved & (idx == SELF)
        if own.any():
            g[own] = self.self_bounds.gradient(self.robot, q32[own], ctx.centres[own], dist[own]).to(g)
        return torch.where(fixed_hit[:, None], torch.zeros_like(g), g)

    def _pair_gradient(self, ctx: Context, q32: torch.Tensor, idx: torch.Tensor, rows: torch.Tensor, g: torch.Tensor, raw: torch.Tensor):
        """Where a point decides (``rows``): the blend's exact gradient, the escape's direction where it
        gave the value, and a certified bound's where it decided (it moved the pair's first-pass value:
        the compiled kernel's test). Returns ``g`` and the network values as the blend/escape changed them."""
        p = pair_points(ctx.points, rows, idx[rows])
        c = ctx.centres[rows]
        raw = raw.clone()
        if self.blend.on:  # first_order.py
            v, gv, w = blended_and_gradient(self.robot, q32[rows], p, raw[rows], self.bounds.moving, self.blend)
            g[rows] = (gv + (1 - w[:, None]) * g[rows].double()).to(g)
            raw[rows] = v.to(raw)
        keys = ctx.key(rows, idx[rows])
        m = ctx.seen.lookup(keys)
        if self.escape.on:  # where the first pass's escape gave the value: its direction (escape.py)
            found, direction = ctx.seen.direction(keys)
            if found.any():
                raw[rows[found]], g[rows[found]] = m[found].to(raw), direction.to(g)
        ar, zero = torch.arange(len(rows), device=p.device), torch.zeros(len(rows), dtype=torch.long, device=p.device)
        lb0, ub0 = self.bounds.fine(c, p[:, None], ar, zero)
        lb, ub = self.bounds.refine(q32[rows], p[:, None], ar, zero, lb0, ub0)
        shell = (lb0 == 0) & (ub0 == 0)  # the bound came from the float64 shell test (culling.refine)
        lifted = (lb > 0) & (lb > m)
        for sel, upper in ((lifted, False), ((ub < 0) & (ub < m) & ~lifted, True)):
            if sel.any():
                g[rows[sel]] = self.bounds.fine_gradient(self.robot, q32[rows[sel]], c[sel], p[sel], upper, exact=shell[sel]).to(g)
        return g, raw
