"""Certified interval of the self term ``d_s(q)`` from geometry alone (docs/query.md, "Certified signs").

``d_s`` is the distance from q to the nearest configuration that self-collides or leaves the joint
limits (the virtual point). With ``lim`` the distance to the nearest face of the limit box and, per
checked sphere pair k, its gap ``g_k = |c_a - c_b| - r_a - r_b`` and speed bound ``pair_lip[k]``
(groundtruth.bounds: only joints that move exactly one of the two spheres change their distance):

- q outside the limits: ``d_s <= -|q - clip(q)|`` (the free set lies inside the box), with equality
  when ``clip(q)`` is free of self-collision (every pair clear by ``GAP_TOL``): it is then the nearest
  free configuration;
- some pair overlaps by more than ``GAP_TOL``: ``d_s <= min_k (g_k + tol) / pair_lip[k] < 0`` (the pair
  needs that much joint motion to separate);
- otherwise ``d_s <= lim`` (a face of the box is that near) and, if every pair is clear by more than
  ``GAP_TOL``, ``d_s >= min(lim, min_k (g_k - tol) / pair_lip[k]) > 0`` (no pair can close sooner);
- a pair within ``GAP_TOL`` of touching (float32 cannot decide it) is decided in float64 at the float32
  configuration, with no tolerance: the same two bounds with ``tol = 0``.

The field clamps its network self term into this interval: the true value lies in it, so the clamp
only moves the estimate toward it, and the sign of the self term becomes exactly the sphere model's.

Both engines' forms live here: ``SelfBounds`` (torch) and the numba functions below it
(``interval_nb``, ``gradient_nb``, ``clip_free_nb``); ``SelfBounds.arrays()`` packs what they read. Each
end of the interval is reported as a kind (``NONE``, ``FACE``, ``BOX``, ``PAIR``) and an argument: for
``FACE`` the face ``2 * joint + side`` (side 0 the lower limit, 1 the upper), for ``PAIR`` the pair's row.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch
from numba import njit

from ...groundtruth.bounds import kinematic_bounds
from ...robots._fk_kernels import centre, column, fk_of
from ..._arrays import contiguous_f32
from .culling import GAP_TOL

# which bound gives an end of the interval (``gradient`` needs it)
NONE, FACE, BOX, PAIR = 0, 1, 2, 3
# rad: a network self term moved by more than this (float32 round-off of two evaluations) was clamped
# to an end of the interval, whose gradient is then the answer's
CLAMPED = 1e-5


class SelfArrays(NamedTuple):
    """The checked sphere pairs ``pi, pj (K,)``, their ``radius_sum`` and ``inv_pair_lip (K,)``, and the
    joint limits ``lower, upper (dof,)``, as the compiled kernel reads them."""

    pi: np.ndarray
    pj: np.ndarray
    radius_sum: np.ndarray
    inv_pair_lip: np.ndarray
    lower: np.ndarray
    upper: np.ndarray


class SelfBounds:
    def __init__(self, robot, cap: float) -> None:
        self._robot = robot  # float64 kinematics for the GAP_TOL shell
        pairs = robot.self_collision_pairs.reshape(-1, 2)
        self.i, self.j = pairs[:, 0].clone(), pairs[:, 1].clone()
        self.radius_sum = (robot.sphere_radius[self.i] + robot.sphere_radius[self.j]).float()
        self.inv_pair_lip = torch.as_tensor(1.0 / kinematic_bounds(robot).pair_lip, dtype=torch.float32).reshape(-1)
        self.lower, self.upper = robot.lower.float().clone(), robot.upper.float().clone()
        self.cap = float(cap)

    def arrays(self) -> SelfArrays:
        return SelfArrays(
            self.i.cpu().numpy().astype(np.int64),
            self.j.cpu().numpy().astype(np.int64),
            contiguous_f32(self.radius_sum),
            contiguous_f32(self.inv_pair_lip),
            contiguous_f32(self.lower),
            contiguous_f32(self.upper),
        )

    def to(self, device) -> "SelfBounds":
        for k in ("i", "j", "radius_sum", "inv_pair_lip", "lower", "upper"):
            setattr(self, k, getattr(self, k).to(device))
        return self

    def _pieces(self, q: torch.Tensor, centres: torch.Tensor):
        """Per configuration: ``lim``, ``face`` (2 * joint + side), the box distance, the pair bounds
        ``-`` / ``+`` tolerance and their pairs."""
        lo, hi = self.lower.to(q), self.upper.to(q)
        to_face = torch.stack([q - lo, hi - q], -1).flatten(-2)  # (B, 2 dof): face 2 * joint + side
        lim, face = to_face.min(-1)
        box = torch.linalg.vector_norm(q - torch.minimum(torch.maximum(q, lo), hi), dim=-1)
        if self.i.numel():
            c = centres.to(q)
            g = torch.linalg.vector_norm(c[:, self.i] - c[:, self.j], dim=-1) - self.radius_sum.to(q)
            inv = self.inv_pair_lip.to(q)
            minus, k_minus = ((g - GAP_TOL) * inv).min(-1)
            plus, k_plus = ((g + GAP_TOL) * inv).min(-1)
            shell = ((lim >= 0) & (minus <= 0) & (plus >= 0)).nonzero(as_tuple=True)[0]
            if shell.numel():  # a pair within GAP_TOL of touching: decide it in float64, no tolerance
                minus, k_minus, plus, k_plus = (t.clone() for t in (minus, k_minus, plus, k_plus))
                c64 = self._robot.spheres_3d(q[shell].double().cpu()).to(q.device)[..., : c.shape[-1]]
                g64 = torch.linalg.vector_norm(c64[:, self.i] - c64[:, self.j], dim=-1) - self.radius_sum.double().to(
                    q.device
                )
                v, k = (g64 * inv.double()).min(-1)
                minus[shell], k_minus[shell], plus[shell], k_plus[shell] = v.to(minus), k, v.to(plus), k
        else:
            minus = plus = torch.full_like(lim, float("inf"))
            k_minus = k_plus = torch.zeros_like(face)
        return lim, face, box, minus, k_minus, plus, k_plus, self._clip_free(q, lim < 0)

    def _clip_free(self, q: torch.Tensor, outside: torch.Tensor) -> torch.Tensor:
        """``(B,)``: q is outside the limits and ``clip(q)``, the nearest configuration of the box, is
        certified free of self-collision (every pair clear by GAP_TOL): then it is the nearest free
        configuration and ``d_s = -|q - clip(q)|`` exactly."""
        free = torch.zeros_like(outside)
        rows = outside.nonzero(as_tuple=True)[0]
        if rows.numel() == 0:
            return free
        if self.i.numel() == 0:
            free[rows] = True
            return free
        clip = torch.minimum(torch.maximum(q[rows], self.lower.to(q)), self.upper.to(q))
        c = self._robot.spheres_3d(clip)[..., :3].to(q)
        g = torch.linalg.vector_norm(c[:, self.i] - c[:, self.j], dim=-1) - self.radius_sum.to(q)
        free[rows] = (g > GAP_TOL).all(-1)
        return free

    def interval(self, q: torch.Tensor, centres: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``q (B, dof)``, sphere ``centres (B, S, dim)`` -> ``lo, hi (B,)`` with ``lo <= d_s <= hi``."""
        return self._ends(self._pieces(q, centres))

    def _ends(self, pieces) -> tuple[torch.Tensor, torch.Tensor]:
        lim, _, box, minus, _, plus, _, clip_free = pieces
        outside = lim < 0
        hi = torch.where(outside, -box, torch.where(plus < 0, plus, lim))
        lo = torch.where(~outside & (minus > 0), torch.minimum(lim, minus), torch.full_like(lim, -self.cap))
        return torch.where(clip_free, -box, lo), hi

    def gradient(self, robot, q: torch.Tensor, centres: torch.Tensor, value: torch.Tensor) -> torch.Tensor:
        """``(M, dof)``: the derivative of the interval end equal to ``value (M,)`` (a clamped self
        term): +-e_k for a limit face, ``-(q - clip) / |q - clip|`` outside the box, and for a pair
        ``n^T (J_a - J_b) / pair_lip`` (n: unit vector c_b -> c_a)."""
        pieces = self._pieces(q, centres)
        lim, face, box, minus, k_minus, plus, k_plus, clip_free = pieces
        lo, hi = self._ends(pieces)
        at_hi = (value.to(hi) - hi).abs() <= (value.to(lo) - lo).abs()
        outside = lim < 0
        kind_hi = torch.where(outside, BOX, torch.where(plus < 0, PAIR, FACE))
        kind_lo = torch.where(
            clip_free, BOX, torch.where(~outside & (minus > 0), torch.where(lim <= minus, FACE, PAIR), NONE)
        )
        kind = torch.where(at_hi, kind_hi, kind_lo)
        k = torch.where(at_hi, k_plus, k_minus)
        M, dof = q.shape
        g = q.new_zeros(M, dof)
        rows = torch.arange(M, device=q.device)
        f = kind == FACE
        g[rows[f], (face // 2)[f]] = torch.where(face % 2 == 0, 1.0, -1.0).to(q)[
            f
        ]  # d(q - lo)/dq = +1, d(hi - q)/dq = -1
        b = kind == BOX
        if b.any():
            d = q[b] - torch.minimum(torch.maximum(q[b], self.lower.to(q)), self.upper.to(q))
            g[b] = -d / box[b, None].clamp_min(1e-12)
        pr = kind == PAIR
        if pr.any():
            kk = k[pr]
            ia, ib = self.i.to(q.device)[kk], self.j.to(q.device)[kk]
            r = rows[pr]
            J = robot.sphere_jacobian(q[pr].double())  # (m, S, dim, dof)
            m = torch.arange(len(r), device=q.device)
            diff = (centres[r, ia] - centres[r, ib]).double()
            n = diff / torch.linalg.vector_norm(diff, dim=-1, keepdim=True).clamp_min(1e-12)
            g[pr] = (
                (n[:, None, :] @ (J[m, ia] - J[m, ib]))[:, 0] * self.inv_pair_lip.to(q.device).double()[kk, None]
            ).to(q)
        return g


# ------------------------------------------------------------------ the compiled twins (numba)
@njit(cache=True)
def interval_nb(q, call, selfb, dim, cap, gap_tol, out):  # pragma: no cover
    """``SelfBounds.interval`` -> ``lo, hi``, from every sphere's centre ``call (S, 3)``; ``out`` (int64,
    4) receives how each end is given: ``kind_lo, kind_hi`` and ``arg_lo, arg_hi`` (module doc)."""
    pi, pj, rsum, inv_pl, q_lo, q_hi = (
        selfb.pi,
        selfb.pj,
        selfb.radius_sum,
        selfb.inv_pair_lip,
        selfb.lower,
        selfb.upper,
    )
    J = q.shape[0]
    lim, face, box2 = np.float32(np.inf), 0, np.float32(0.0)
    for j in range(J):
        if q[j] - q_lo[j] < lim:
            lim, face = q[j] - q_lo[j], 2 * j
        if q_hi[j] - q[j] < lim:
            lim, face = q_hi[j] - q[j], 2 * j + 1
        e = max(q_lo[j] - q[j], q[j] - q_hi[j], np.float32(0.0))
        box2 += e * e
    minus, k_minus, plus, k_plus = np.float32(np.inf), 0, np.float32(np.inf), 0
    for k in range(pi.shape[0]):
        d2 = np.float32(0.0)
        for c in range(dim):
            d2 += (call[pi[k], c] - call[pj[k], c]) ** 2
        g = np.sqrt(d2) - rsum[k]
        if (g - gap_tol) * inv_pl[k] < minus:
            minus, k_minus = (g - gap_tol) * inv_pl[k], k
        if (g + gap_tol) * inv_pl[k] < plus:
            plus, k_plus = (g + gap_tol) * inv_pl[k], k
    if lim < 0:
        hi, out[1], out[3] = -np.sqrt(box2), BOX, 0
    elif plus < 0:
        hi, out[1], out[3] = plus, PAIR, k_plus
    else:
        hi, out[1], out[3] = lim, FACE, face
    if lim >= 0 and minus > 0:
        lo, out[0], out[2] = (lim, FACE, face) if lim <= minus else (minus, PAIR, k_minus)
    else:
        lo, out[0], out[2] = np.float32(-cap), NONE, 0
    return lo, hi


@njit(cache=True)
def gradient_nb(q, R, t, kin, selfb, dim, kind, arg, g_out):  # pragma: no cover
    """The derivative of the interval end ``(kind, arg)`` (``SelfBounds.gradient``)."""
    axis, revolute, body, local, moves = kin.axis, kin.revolute, kin.body, kin.local, kin.moves
    pi, pj, inv_pl, q_lo, q_hi = selfb.pi, selfb.pj, selfb.inv_pair_lip, selfb.lower, selfb.upper
    J = q.shape[0]
    for j in range(J):
        g_out[j] = 0.0
    if kind == FACE:  # d(q_j - lo_j)/dq_j = +1, d(hi_j - q_j)/dq_j = -1
        g_out[arg // 2] = 1.0 if arg % 2 == 0 else -1.0
    elif kind == BOX:
        e = np.empty(J, dtype=np.float32)
        n2 = np.float32(0.0)
        for j in range(J):
            e[j] = q[j] - min(max(q[j], q_lo[j]), q_hi[j])
            n2 += e[j] * e[j]
        n = max(np.sqrt(n2), np.float32(1e-12))
        for j in range(J):
            g_out[j] = -e[j] / n
    elif kind == PAIR:
        a, b = np.empty(3, dtype=np.float32), np.empty(3, dtype=np.float32)
        centre(R, t, body, local, pi[arg], a)
        centre(R, t, body, local, pj[arg], b)
        n = np.zeros(3, dtype=np.float32)
        norm = np.float32(0.0)
        for c in range(dim):
            n[c] = a[c] - b[c]
            norm += n[c] * n[c]
        norm = max(np.sqrt(norm), np.float32(1e-12))
        ca, cb = np.zeros(3, dtype=np.float32), np.zeros(3, dtype=np.float32)
        for j in range(J):
            ma, mb = moves[pi[arg], j], moves[pj[arg], j]
            if ma:
                column(R, t, axis, revolute, j, a, ca)
            if mb:
                column(R, t, axis, revolute, j, b, cb)
            acc = np.float32(0.0)
            for c in range(dim):
                acc += n[c] * ((ca[c] if ma else np.float32(0.0)) - (cb[c] if mb else np.float32(0.0)))
            g_out[j] = acc / norm * inv_pl[arg]


@njit(cache=True)
def clip_free_nb(q, kin, selfb, dim, gap_tol):  # pragma: no cover
    """q outside the limits and ``clip(q)`` free of self-collision (every pair clear by gap_tol): then
    ``d_s = -|q - clip(q)|`` exactly (``SelfBounds._clip_free``)."""
    body, local = kin.body, kin.local
    pi, pj, rsum, q_lo, q_hi = selfb.pi, selfb.pj, selfb.radius_sum, selfb.lower, selfb.upper
    J = q.shape[0]
    clip = np.empty(J, dtype=np.float32)
    for j in range(J):
        clip[j] = min(max(q[j], q_lo[j]), q_hi[j])
    R = np.empty((J, 3, 3), dtype=np.float32)
    t = np.empty((J, 3), dtype=np.float32)
    fk_of(clip, kin, R, t)
    a, b = np.empty(3, dtype=np.float32), np.empty(3, dtype=np.float32)
    for k in range(pi.shape[0]):
        centre(R, t, body, local, pi[k], a)
        centre(R, t, body, local, pj[k], b)
        d2 = np.float32(0.0)
        for c in range(dim):
            d2 += (a[c] - b[c]) ** 2
        if not np.sqrt(d2) - rsum[k] > gap_tol:
            return False
    return True
