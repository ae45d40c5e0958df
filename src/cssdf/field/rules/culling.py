"""Certified lower bound of the C-space distance from workspace geometry (docs/query.md).

Sphere s moves at most ``lip[s]`` metres per radian of joint motion (``groundtruth.bounds``: only the
joints upstream of its link count). To touch p it must close its gap ``|p - c_s(q)| - r_s``, so
``d_c(p, q) >= gap_s / lip[s]``. Near q the sphere is slower than that: its speed at q is at most ``A_s``
and along a unit-speed path it grows by at most ``G_s`` per radian (groundtruth.bounds), so over ``r``
rad it moves at most ``A_s r + G_s r^2 / 2``, and closing the gap needs ``r >= 2 gap / (A_s + sqrt(A_s^2
+ 2 G_s gap))``. Two such pairs hold: the Frobenius norm ``|J_s(q)|_F`` (the centre's distances from
the joint axes) with ``growth``, and the spectral norm ``|J_s(q)|_2`` (the fastest the centre moves per
unit of joint speed) with ``spectral_growth``; the speeds are ``(..., 2)`` arrays in that order, as are
the growths. The bound is the largest of the three, ``LB(p, q) = min_s lower(gap_s)`` over the moving
spheres (``lower_nb``). Measured on Panda MPC and planning states, the Frobenius pair puts 2-3x fewer
points below the answer than ``lip`` alone; the spectral pair beside it leaves 0.63-0.65x the network rows
at 0.1-0.3 rad and 0.84-0.88x at 0.3-0.6 rad (obstacle-decided Panda states, 1e4 points:
results/bench_near_obstacles.md). ``A_s`` is raised by ``SPEED_ROUNDOFF`` so that float32 columns cannot
understate it. Base-fixed spheres
never move: a point inside one collides in every configuration, a point outside it is never touched
by it. The bound is exact geometry (no network), so culling with it is certified up to the network's
own error (the margin). Gaps below ``GAP_TOL`` (0.01 mm) count as zero, so float32 round-off can never
call a point on a sphere's surface clear of it.

Two levels keep it cheap for 1e5 points: each link's spheres sit inside one bounding sphere (radius
``R_g``, speed bound ``max lip``), whose gap over speed bounds every member's from below; only points
that this coarse bound cannot dismiss get the per-sphere bound. A query evaluates the ``FIRST_ROUND``
points of smallest coarse bound first; they bound the answer from above, and the rest is culled
against that.

Both engines' forms live here: ``CullingBounds`` (torch) and the numba functions below it, named after
the method they mirror (``fine`` / ``fine_nb``); ``CullingBounds.arrays()`` packs what the numba side reads.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch
from numba import njit

from ..._arrays import contiguous_f32
from ...groundtruth.bounds import kinematic_bounds
from ...robots._fk_kernels import centre, column, column_from, fk_of, world_axes
from .first_order import unit_towards


# m: gaps this small count as touching, so float32 geometry can never call a touching point clear
# (or a grazing one held). Measured float32 sphere-centre error vs float64: <= 2.6e-7 m Panda, 9.4e-7 m
# planar2 over 2e4 configurations (tests/field/test_certified_signs.py keeps it below GAP_TOL / 10).
GAP_TOL = 1e-5
FIRST_ROUND = 16  # points of smallest coarse bound evaluated first (both engines)
# relative and absolute (m/rad) raise of the speed at q: float32 columns are within ~1e-6 of the exact ones
SPEED_ROUNDOFF, SPEED_FLOOR = 1e-4, 1e-6
POWER_STEPS = 200  # power iterations for the top singular vector where J J^T's top eigenvalue is (nearly) repeated


class CullingArrays(NamedTuple):
    """The bounds as the compiled kernel reads them: the moving spheres' indices ``moving (S_m,)``,
    ``radius``, ``inv_lip (S_m,)`` and ``growth (S_m, 2)`` (Frobenius, spectral); ``group_of (S_m,)`` each
    one's link group, whose bounding sphere has ``group_radius``, ``group_inv_lip (G,)`` and ``group_growth
    (G, 2)``; ``gap_tol``."""

    moving: np.ndarray
    radius: np.ndarray
    inv_lip: np.ndarray
    growth: np.ndarray
    group_of: np.ndarray
    group_radius: np.ndarray
    group_inv_lip: np.ndarray
    group_growth: np.ndarray
    gap_tol: np.float32


class CullingBounds:
    def __init__(self, robot) -> None:
        self._robot = robot  # float64 kinematics for the GAP_TOL shell (refine)
        kb = kinematic_bounds(robot)
        body = robot.sphere_body.numpy()
        moving = np.flatnonzero(body >= 0)
        self.moving = torch.as_tensor(moving)
        self.radius = robot.sphere_radius.float()[self.moving]
        self.inv_lip = torch.as_tensor(1.0 / kb.lip[moving], dtype=torch.float32)
        self.growth = torch.as_tensor(kb.growths[moving], dtype=torch.float32)
        self.dim = robot.workspace_dim
        centres = robot.spheres(robot.home[None].double().numpy())[0, moving, : self.dim]
        groups = [np.flatnonzero(body[moving] == b) for b in np.unique(body[moving])]
        self.groups = [torch.as_tensor(g) for g in groups]
        R = [max(np.linalg.norm(centres[g] - centres[g].mean(0), axis=1) + self.radius.numpy()[g]) for g in groups]
        self.group_radius = torch.tensor(R, dtype=torch.float32)
        self.group_inv_lip = torch.tensor([float(self.inv_lip[g].min()) for g in self.groups], dtype=torch.float32)
        self.group_growth = torch.stack([self.growth[g].amax(0) for g in self.groups])
        self._member = torch.zeros(len(groups), len(moving))
        for k, g in enumerate(groups):
            self._member[k, g] = 1.0 / len(g)  # group centre = mean of its (rigidly attached) centres

    def arrays(self) -> CullingArrays:
        group_of = np.zeros(len(self.moving), dtype=np.int64)
        for k, members in enumerate(self.groups):
            group_of[members.cpu().numpy()] = k
        return CullingArrays(
            self.moving.cpu().numpy().astype(np.int64),
            contiguous_f32(self.radius),
            contiguous_f32(self.inv_lip),
            contiguous_f32(self.growth),
            group_of,
            contiguous_f32(self.group_radius),
            contiguous_f32(self.group_inv_lip),
            contiguous_f32(self.group_growth),
            np.float32(GAP_TOL),
        )

    def to(self, device) -> "CullingBounds":
        for k in ("moving", "radius", "inv_lip", "growth", "group_radius", "group_inv_lip", "group_growth", "_member"):
            setattr(self, k, getattr(self, k).to(device))
        self.groups = [g.to(device) for g in self.groups]
        return self

    @staticmethod
    def speeds(jacobian: torch.Tensor) -> torch.Tensor:
        """``jacobian (B, S_m, dim, dof)`` of the moving spheres -> their speed bounds at q ``(B, S_m, 2)``:
        ``|J_s|_F`` and ``|J_s|_2`` (at most the first), each raised by the round-off allowance
        (``speeds_nb``)."""
        frobenius = torch.linalg.matrix_norm(jacobian) * (1 + SPEED_ROUNDOFF) + SPEED_FLOOR
        spectral = torch.linalg.matrix_norm(jacobian, ord=2) * (1 + SPEED_ROUNDOFF) + SPEED_FLOOR
        return torch.stack([frobenius, torch.minimum(spectral, frobenius)], -1)

    def group_speeds(self, speed: torch.Tensor) -> torch.Tensor:
        """``(B, S_m, 2)`` -> each link's largest member speeds ``(B, G, 2)`` (``group_speeds_nb``)."""
        return torch.stack([speed[:, g].amax(1) for g in self.groups], 1)

    @staticmethod
    def lower(gap: torch.Tensor, inv_lip: torch.Tensor, speed: torch.Tensor, growth: torch.Tensor) -> torch.Tensor:
        """The joint motion a sphere needs to close ``gap (...)`` (0 where ``gap <= 0``), broadcast, with
        ``speed`` and ``growth`` of shape ``(..., 2)``: the largest of ``gap / lip`` and, per pair, ``2 gap /
        (A + sqrt(A^2 + 2 G gap))`` (the module doc; ``lower_nb``)."""
        g = gap.clamp_min(0.0)
        g2 = g[..., None]
        local = (2 * g2 / (speed + torch.sqrt(speed * speed + 2 * growth * g2))).amax(-1)
        return torch.maximum(g * inv_lip, local)

    def coarse(self, centres: torch.Tensor, points: torch.Tensor, speed: torch.Tensor) -> torch.Tensor:
        """``centres (B, S, dim)`` (all spheres), ``points (1|B, N, dim)``, the moving spheres' ``speed (B,
        S_m)`` -> ``(B, N)``: the per-link bound, <= the per-sphere one (valid, cheaper)."""
        c = centres[:, self.moving]
        B, N = c.shape[0], points.shape[1]
        if N == 0:
            return c.new_zeros(B, 0)
        gc = self._member.to(c) @ c  # (B, G, dim)
        gap = torch.cdist(points, gc) - (self.group_radius + GAP_TOL)
        lb = self.lower(gap, self.group_inv_lip, self.group_speeds(speed)[:, None], self.group_growth).amin(-1)
        return lb.expand(B, N) if lb.shape[0] != B else lb

    def fine(
        self, centres: torch.Tensor, points: torch.Tensor, b: torch.Tensor, i: torch.Tensor, speed: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """The per-sphere bounds of the pairs ``(b, i)`` -> ``LB, UB (M,)``: ``d_c >= LB`` (> 0 when no
        sphere comes within GAP_TOL of p) and ``d_c <= UB`` (< 0 when a sphere holds p deeper than
        GAP_TOL: escaping sphere s needs ``depth_s / lip_s`` of joint motion; 0 otherwise, no bound).
        ``speed (B, S_m)``: the moving spheres' speed bounds at each configuration (``speeds``)."""
        c = centres[:, self.moving]
        p = points[b if points.shape[0] > 1 else torch.zeros_like(b), i]  # (M, dim)
        dist = torch.linalg.vector_norm(p[:, None, :] - c[b], dim=-1)
        lb = self.lower(dist - (self.radius + GAP_TOL), self.inv_lip, speed[b], self.growth).amin(-1)
        ub = ((dist - (self.radius - GAP_TOL)).clamp_max_(0.0) * self.inv_lip).amin(-1)
        return lb, ub

    def refine(
        self,
        q: torch.Tensor,
        points: torch.Tensor,
        b: torch.Tensor,
        i: torch.Tensor,
        lb: torch.Tensor,
        ub: torch.Tensor,
        speed: torch.Tensor,
    ):
        """Inside the float32 shell (``LB = UB = 0``: a sphere within GAP_TOL of p, none holding it deeper)
        the sphere model's answer is decided in float64 at the float32 inputs: ``LB = min_s lower(gap_s)
        > 0`` if every gap is positive, ``UB = min_s min(gap_s, 0) / lip_s < 0`` if one is negative (the
        same bounds with no tolerance). ``q (B, dof)``, ``speed (B, S_m)``; returns new ``lb, ub``."""
        shell = ((lb == 0) & (ub == 0)).nonzero(as_tuple=True)[0]
        if shell.numel() == 0:
            return lb, ub
        gap = self._exact_gaps(
            q[b[shell]], points[b[shell] if points.shape[0] > 1 else torch.zeros_like(shell), i[shell]]
        )
        inv = self.inv_lip.double().to(q.device)
        lb, ub = lb.clone(), ub.clone()
        lb[shell] = self.lower(gap, inv, speed[b[shell]].double(), self.growth.double()).amin(-1).to(lb)
        ub[shell] = (gap.clamp_max(0.0) * inv).amin(-1).to(ub)
        return lb, ub

    def _exact_gaps(self, q: torch.Tensor, p: torch.Tensor) -> torch.Tensor:
        """float64 gaps ``(M, S_moving)`` of ``p (M, dim)`` to the moving spheres at ``q (M, dof)``."""
        c = self._robot.spheres_3d(q.double().cpu()).to(q.device)[:, self.moving.to(q.device), : self.dim]
        return torch.linalg.vector_norm(p.double()[:, None, :] - c, dim=-1) - self.radius.double().to(q.device)

    def fine_gradient(
        self, robot, q: torch.Tensor, centres: torch.Tensor, p: torch.Tensor, upper: bool = False, exact=None
    ) -> torch.Tensor:
        """``dLB/dq`` (or ``dUB/dq`` with ``upper``) ``(M, dof)`` of one pair per configuration (``q (M,
        dof)``, its sphere ``centres (M, S, dim)``, ``p (M, dim)``), where the bound is not 0, at the sphere
        s that gives it (n: unit vector c_s -> p). UB is ``(|p - c_s| - r_s + tol) / lip_s``: ``-n^T J_s /
        lip_s``. LB is ``lower(gap_s)``, whose speed at q depends on q too: differentiated by autograd in
        float64 (the reference for ``lower_gradient_nb``'s closed form). ``exact (M,)``: rows whose bound
        ``refine`` gave, with no tolerance."""
        if not upper:
            return self._lower_gradient(robot, q, p, exact)
        J = robot.sphere_jacobian(q.double())[:, self.moving]  # (M, S', dim, dof)
        diff = p.double()[:, None, :] - centres[:, self.moving].double()
        dist = torch.linalg.vector_norm(diff, dim=-1)
        s = ((dist - self.radius.double() + GAP_TOL) * self.inv_lip.double()).argmin(1)
        if exact is not None and exact.any():  # a bound refined in float64 (refine): its sphere, found the same way
            s[exact] = (self._exact_gaps(q[exact], p[exact]) * self.inv_lip.double()).argmin(1)
        rows = torch.arange(len(q))
        n = diff[rows, s] / dist[rows, s, None].clamp_min(1e-12)
        return (-(n[:, None, :] @ J[rows, s])[:, 0] * self.inv_lip.double()[s, None]).to(q.dtype)

    def _lower_gradient(self, robot, q: torch.Tensor, p: torch.Tensor, exact) -> torch.Tensor:
        tol = torch.full((len(q), 1), GAP_TOL, dtype=torch.float64, device=q.device)
        if exact is not None:
            tol[exact] = 0.0
        q64 = q.detach().double().requires_grad_(True)
        with torch.enable_grad():
            c = robot._centres(q64)[:, self.moving, : self.dim]
            speed = self.speeds(robot._sphere_jacobian(q64)[:, self.moving])
            gap = torch.linalg.vector_norm(p.double()[:, None, :] - c, dim=-1) - self.radius.double() - tol
            lbs = self.lower(gap, self.inv_lip.double(), speed, self.growth.double())  # (M, S_m)
            v = lbs.gather(1, lbs.detach().argmin(1, keepdim=True))
            (g,) = torch.autograd.grad(v.sum(), q64)
        return g.to(q.dtype)


# ------------------------------------------------------------------ the compiled twins (numba)
@njit(cache=True, inline="always")
def _local_nb(gap, speed, growth):  # pragma: no cover
    """``2 gap / (A + sqrt(A^2 + 2 G gap))``: the joint motion a sphere of speed ``A`` growing at ``G`` needs."""
    return (gap + gap) / (speed + np.sqrt(speed * speed + (growth + growth) * gap))


@njit(cache=True, inline="always")
def lower_nb(gap, inv_lip, speed, growth):  # pragma: no cover
    """``CullingBounds.lower`` for one sphere (``speed``, ``growth``: its two pairs, ``(2,)``): the joint motion
    needed to close ``gap`` (0 if ``gap <= 0``)."""
    if not gap > 0:
        return gap * 0
    best = gap * inv_lip
    for c in range(2):
        best = max(best, _local_nb(gap, speed[c], growth[c]))
    return best


@njit(cache=True, inline="always")
def _largest_eigenvalue(M):  # pragma: no cover
    """The largest eigenvalue of the symmetric 3x3 float64 ``M`` (the trigonometric closed form)."""
    p1 = M[0, 1] * M[0, 1] + M[0, 2] * M[0, 2] + M[1, 2] * M[1, 2]
    q = (M[0, 0] + M[1, 1] + M[2, 2]) / 3.0
    if p1 <= 1e-300:
        return max(M[0, 0], max(M[1, 1], M[2, 2]))
    a, b, c = M[0, 0] - q, M[1, 1] - q, M[2, 2] - q
    p = np.sqrt((a * a + b * b + c * c + 2.0 * p1) / 6.0)
    det = (
        a * (b * c - M[1, 2] * M[1, 2])
        - M[0, 1] * (M[0, 1] * c - M[1, 2] * M[0, 2])
        + M[0, 2] * (M[0, 1] * M[1, 2] - b * M[0, 2])
    )
    r = min(1.0, max(-1.0, det / (2.0 * p * p * p)))
    return q + 2.0 * p * np.cos(np.arccos(r) / 3.0)


@njit(cache=True, inline="always")
def _add_outer(M, c):  # pragma: no cover
    """``M += c c^T`` in float64 (``M (3, 3)``, ``c (3,)`` a Jacobian column): ``J J^T`` a column at a time."""
    for a in range(3):
        for b in range(3):
            M[a, b] += np.float64(c[a]) * np.float64(c[b])


@njit(cache=True)
def speeds_nb(cm, moving, kin, R, t, out):  # pragma: no cover
    """``out (S_m, 2)``: each moving sphere's speed bounds at q, ``|J_s|_F`` (the root sum of its Jacobian
    columns' squared lengths) and ``|J_s|_2`` (the root of ``J J^T``'s largest eigenvalue, in float64; at
    most the first), each raised by the round-off allowance (``CullingBounds.speeds``)."""
    J = R.shape[0]
    aw = np.empty((J, 3), dtype=np.float32)
    world_axes(R, kin.axis, aw)
    col = np.empty(3, dtype=np.float32)
    M = np.empty((3, 3))
    for s in range(cm.shape[0]):
        acc = np.float32(0.0)
        M[:] = 0.0
        for j in range(J):
            if kin.moves[moving[s], j]:
                column_from(aw, t, kin.revolute, j, cm[s], col)
                acc += col[0] * col[0] + col[1] * col[1] + col[2] * col[2]
                _add_outer(M, col)
        frobenius = np.sqrt(acc) * np.float32(1 + SPEED_ROUNDOFF) + np.float32(SPEED_FLOOR)
        lam = max(_largest_eigenvalue(M), 0.0)
        spectral = np.float32(np.sqrt(lam) * (1 + SPEED_ROUNDOFF) + SPEED_FLOOR)
        out[s, 0] = frobenius
        out[s, 1] = min(spectral, frobenius)


@njit(cache=True)
def group_speeds_nb(speed, group_of, n_groups):  # pragma: no cover
    """Each link's largest member speeds ``(G, 2)`` (``CullingBounds.group_speeds``)."""
    out = np.zeros((n_groups, 2), dtype=np.float32)
    for k in range(speed.shape[0]):
        for c in range(2):
            out[group_of[k], c] = max(out[group_of[k], c], speed[k, c])
    return out


@njit(cache=True, inline="always")
def bound_nb(p, c, radius, inv_lip, speed, growth, gap_tol):  # pragma: no cover
    """``min_k lower(|p - c_k| - r_k - tol)`` over the spheres (or link spheres) ``c`` with their
    ``inv_lip``, ``speed`` and ``growth``, and the k that gives it."""
    best, arg = np.float32(np.inf), 0
    for k in range(c.shape[0]):
        d2 = np.float32(0.0)
        for a in range(p.shape[0]):
            d2 += (p[a] - c[k, a]) ** 2
        v = lower_nb(np.sqrt(d2) - (radius[k] + gap_tol), inv_lip[k], speed[k], growth[k])
        if v < best:
            best, arg = v, k
    return best, arg


@njit(cache=True)
def fine_nb(p, c, radius, inv_lip, speed, growth, gap_tol):  # pragma: no cover
    """The per-sphere ``LB = min_k lower(|p - c_k| - (r_k + tol))`` and ``UB = min_k min(|p - c_k| -
    (r_k - tol), 0) / lip_k`` (``CullingBounds.fine``), with the k of each."""
    lb, k_lb, ub, k_ub = np.float32(np.inf), 0, np.float32(0.0), 0
    for k in range(c.shape[0]):
        d2 = np.float32(0.0)
        for a in range(p.shape[0]):
            d2 += (p[a] - c[k, a]) ** 2
        dist = np.sqrt(d2)
        v = lower_nb(dist - (radius[k] + gap_tol), inv_lip[k], speed[k], growth[k])
        if v < lb:
            lb, k_lb = v, k
        gap = dist - (radius[k] - gap_tol)
        v = (gap if gap < 0 else np.float32(0.0)) * inv_lip[k]
        if v < ub:
            ub, k_ub = v, k
    return lb, k_lb, ub, k_ub


@njit(cache=True)
def link_centres_nb(cm, group_of, n_groups):  # pragma: no cover
    """Centres of the per-link bounding spheres: the mean of each link's (rigidly attached) centres."""
    gc = np.zeros((n_groups, 3), dtype=np.float32)
    count = np.zeros(n_groups, dtype=np.float32)
    for k in range(cm.shape[0]):
        count[group_of[k]] += 1
        for a in range(3):
            gc[group_of[k], a] += cm[k, a]
    for g in range(n_groups):
        for a in range(3):
            gc[g, a] /= count[g]
    return gc


@njit(cache=True)
def fine_gradient_nb(p, cm, s, inv_lip, moving, kin, R, t, g_out):  # pragma: no cover
    """``dLB/dq = -n^T J_s / lip_s`` for the moving sphere s that gives a nonzero bound (LB or UB: both
    are ``(|p - c_s| - r_s -+ tol) / lip_s`` there; n: unit vector c_s -> p; ``CullingBounds.fine_gradient``)."""
    dim = p.shape[0]
    n = np.zeros(3, dtype=np.float32)
    unit_towards(p, cm, s, n)
    col = np.zeros(3, dtype=np.float32)
    for j in range(g_out.shape[0]):
        g_out[j] = 0.0
        if not kin.moves[moving[s], j]:
            continue
        column(R, t, kin.axis, kin.revolute, j, cm[s], col)
        acc = np.float32(0.0)
        for a in range(dim):
            acc += n[a] * col[a]
        g_out[j] = -acc * inv_lip[s]


@njit(cache=True, inline="always")
def _top_singular(col, moved, J, u, v):  # pragma: no cover
    """The top singular vectors of the Jacobian whose columns are ``col (J, 3)`` (``moved``: the joints
    that move the sphere; the others' columns count as 0): ``u (3,)`` the eigenvector of ``J J^T``'s
    largest eigenvalue and ``v (J,) = J^T u / |J|_2``. Where that eigenvalue is simple and apart from the
    next, ``u`` is the cross product of two rows of ``J J^T - lambda I`` (exact); where the cross products
    are small against ``|J J^T|^2`` (a repeated or nearly repeated eigenvalue), power iteration from the
    largest column of ``J J^T`` gives a vector of its top eigenspace (any one is a subgradient's)."""
    M = np.zeros((3, 3))
    for j in range(J):
        if moved[j]:
            _add_outer(M, col[j])
    scale = M[0, 0] + M[1, 1] + M[2, 2]  # |J|_F^2 >= |M|_2
    lam = _largest_eigenvalue(M)
    N = M.copy()
    for a in range(3):
        N[a, a] -= lam
    best = -1.0
    for r0, r1 in ((0, 1), (0, 2), (1, 2)):
        x0 = N[r0, 1] * N[r1, 2] - N[r0, 2] * N[r1, 1]
        x1 = N[r0, 2] * N[r1, 0] - N[r0, 0] * N[r1, 2]
        x2 = N[r0, 0] * N[r1, 1] - N[r0, 1] * N[r1, 0]
        n2 = x0 * x0 + x1 * x1 + x2 * x2
        if n2 > best:
            best = n2
            u[0], u[1], u[2] = x0, x1, x2
    if not best > (1e-6 * scale * scale) ** 2:  # (nearly) repeated: power iteration
        k = 0
        for a in range(1, 3):
            if M[a, a] > M[k, k]:
                k = a
        u[0], u[1], u[2] = M[0, k], M[1, k], M[2, k]
        for _ in range(POWER_STEPS):
            w0 = M[0, 0] * u[0] + M[0, 1] * u[1] + M[0, 2] * u[2]
            w1 = M[1, 0] * u[0] + M[1, 1] * u[1] + M[1, 2] * u[2]
            w2 = M[2, 0] * u[0] + M[2, 1] * u[1] + M[2, 2] * u[2]
            norm = np.sqrt(max(w0 * w0 + w1 * w1 + w2 * w2, 1e-300))
            u[0], u[1], u[2] = w0 / norm, w1 / norm, w2 / norm
    norm = np.sqrt(max(u[0] * u[0] + u[1] * u[1] + u[2] * u[2], 1e-300))
    for a in range(3):
        u[a] /= norm
    sigma = 0.0
    for j in range(J):
        v[j] = (col[j, 0] * u[0] + col[j, 1] * u[1] + col[j, 2] * u[2]) if moved[j] else 0.0
        sigma += v[j] * v[j]
    sigma = np.sqrt(sigma)
    for j in range(J):
        v[j] /= max(sigma, 1e-300)


@njit(cache=True)
def lower_gradient_nb(p, cm, s, radius, inv_lip, speed, growth, gap_tol, moving, kin, R, t, g_out):  # pragma: no cover
    """``dLB/dq`` where ``LB = lower(gap_s)`` decides (``CullingBounds._lower_gradient``). Where ``gap /
    lip`` gives it, ``fine_gradient_nb``. Where a local term ``f = 2 gap / (A + S)``, ``S = sqrt(A^2 + 2 G
    gap)``, does: ``df = (dgap - f dA) / S`` with ``dgap_j = -n . col_j`` and, for the Frobenius pair,
    ``dA_j = (1 + SPEED_ROUNDOFF) / |J_s| sum_k (a_k x r_k) . (a_k x col_j)`` over the revolute joints k
    upstream of j (a joint downstream of k moves the centre relative to k's axis; upstream ones and k
    itself rotate both together: groundtruth/bounds.py); for the spectral pair ``dA_j = (1 +
    SPEED_ROUNDOFF) u^T (dJ/dq_j) v`` (u, v: J's top singular vectors; column k's derivative along j is
    ``a_j x col_k`` where j is k or above it and j is revolute, ``a_k x col_j`` where k is above j and
    revolute)."""
    J = g_out.shape[0]
    d2 = np.float32(0.0)
    for a in range(p.shape[0]):
        d2 += (p[a] - cm[s, a]) ** 2
    gap = np.sqrt(d2) - (radius[s] + gap_tol)
    pair, f = -1, gap * inv_lip[s]
    if gap > 0:
        for c in range(2):
            local = _local_nb(gap, speed[s, c], growth[s, c])
            if local > f:
                pair, f = c, local
    if pair < 0:
        fine_gradient_nb(p, cm, s, inv_lip, moving, kin, R, t, g_out)
        return
    A, B = speed[s, pair], growth[s, pair]
    S = np.sqrt(A * A + (B + B) * gap)
    n = np.zeros(3, dtype=np.float32)
    unit_towards(p, cm, s, n)
    aw = np.empty((J, 3), dtype=np.float32)
    w = np.zeros((J, 3), dtype=np.float32)  # a_k x (c - o_k), 0 where k is prismatic or does not move s
    col = np.zeros((J, 3), dtype=np.float32)
    moved = np.zeros(J, dtype=np.bool_)
    a0 = np.float32(0.0)
    world_axes(R, kin.axis, aw)
    for j in range(J):
        if not kin.moves[moving[s], j]:
            continue
        moved[j] = True
        column_from(aw, t, kin.revolute, j, cm[s], col[j])
        a0 += col[j, 0] ** 2 + col[j, 1] ** 2 + col[j, 2] ** 2
        if kin.revolute[j]:
            w[j] = col[j]
    a0 = np.sqrt(a0)
    u = np.zeros(3)
    v = np.zeros(J)
    if pair == 1:
        _top_singular(col, moved, J, u, v)
    for j in range(J):
        g_out[j] = 0.0
        if not moved[j]:
            continue
        dgap = -(n[0] * col[j, 0] + n[1] * col[j, 1] + n[2] * col[j, 2])  # n is 0 beyond dim
        dA = 0.0
        if pair == 0:
            for k in range(J):
                if k == j or not kin.ancestors[j, k] or not kin.revolute[k] or not moved[k]:
                    continue
                x0 = aw[k, 1] * col[j, 2] - aw[k, 2] * col[j, 1]  # a_k x col_j
                x1 = aw[k, 2] * col[j, 0] - aw[k, 0] * col[j, 2]
                x2 = aw[k, 0] * col[j, 1] - aw[k, 1] * col[j, 0]
                dA += w[k, 0] * x0 + w[k, 1] * x1 + w[k, 2] * x2
            dA /= max(a0, np.float32(1e-12))
        else:
            for k in range(J):
                if not moved[k] or v[k] == 0.0:
                    continue
                if kin.ancestors[k, j] and kin.revolute[j]:  # j is k or above it: a_j x col_k
                    ax, c = aw[j], col[k]
                elif kin.ancestors[j, k] and k != j and kin.revolute[k]:  # k above j: a_k x col_j
                    ax, c = aw[k], col[j]
                else:
                    continue
                x0 = ax[1] * c[2] - ax[2] * c[1]
                x1 = ax[2] * c[0] - ax[0] * c[2]
                x2 = ax[0] * c[1] - ax[1] * c[0]
                dA += v[k] * (u[0] * x0 + u[1] * x1 + u[2] * x2)
        dA *= 1 + SPEED_ROUNDOFF
        g_out[j] = (dgap - f * np.float32(dA)) / S


@njit(cache=True)
def centres64_nb(q, kin64, out):  # pragma: no cover
    """Every sphere's centre ``out (S, 3)`` in float64 at the float32 configuration ``q`` (the GAP_TOL
    shell is decided in float64: ``CullingBounds.refine``, self_bounds.py); ``kin64`` the float64
    ``KinematicArrays``."""
    J = q.shape[0]
    R = np.empty((J, 3, 3))
    t = np.empty((J, 3))
    fk_of(q.astype(np.float64), kin64, R, t)
    for k in range(kin64.body.shape[0]):
        centre(R, t, kin64.body, kin64.local, k, out[k])


@njit(cache=True, inline="always")
def moving_rows_nb(c64, moving, dim):  # pragma: no cover
    """The moving spheres' rows of ``c64``, first ``dim`` coordinates."""
    out = np.empty((moving.shape[0], dim))
    for k in range(moving.shape[0]):
        for a in range(dim):
            out[k, a] = c64[moving[k], a]
    return out
