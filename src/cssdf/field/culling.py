"""Certified lower bound of the C-space distance from workspace geometry (docs/query.md).

Sphere s moves at most ``lip[s]`` metres per radian of joint motion (``groundtruth.bounds``: only the
joints upstream of its link count). To touch p it must close its gap ``|p - c_s(q)| - r_s``, so
``d_c(p, q) >= LB(p, q) = min_s max(gap_s, 0) / lip[s]`` over the moving spheres. Base-fixed spheres
never move: a point inside one collides in every configuration, a point outside it is never touched
by it. The bound is exact geometry (no network), so culling with it is certified up to the network's
own error (the margin). Gaps below ``GAP_TOL`` (0.01 mm) count as zero, so float32 round-off can never
call a point on a sphere's surface clear of it.

Two levels keep it cheap for 1e5 points: each link's spheres sit inside one bounding sphere (radius
``R_g``, speed bound ``max lip``), whose gap over speed bounds every member's from below; only points
that this coarse bound cannot dismiss get the per-sphere bound.
"""

from __future__ import annotations

import numpy as np
import torch

from ..groundtruth.bounds import kinematic_bounds


# m: gaps this small count as touching, so float32 geometry can never call a touching point clear
# (or a grazing one held). Measured float32 sphere-centre error vs float64: <= 2.6e-7 m Panda, 9.4e-7 m
# planar2 over 2e4 configurations (tests/field/test_certified_signs.py keeps it below GAP_TOL / 10).
GAP_TOL = 1e-5


class CullingBounds:
    def __init__(self, robot) -> None:
        self._robot = robot  # float64 kinematics for the GAP_TOL shell (refine)
        kb = kinematic_bounds(robot)
        body = robot.sphere_body.numpy()
        moving = np.flatnonzero(body >= 0)
        self.moving = torch.as_tensor(moving)
        self.radius = robot.sphere_radius.float()[self.moving]
        self.inv_lip = torch.as_tensor(1.0 / kb.lip[moving], dtype=torch.float32)
        self.dim = robot.workspace_dim
        centres = robot.spheres(robot.home[None].double().numpy())[0, moving, : self.dim]
        groups = [np.flatnonzero(body[moving] == b) for b in np.unique(body[moving])]
        self.groups = [torch.as_tensor(g) for g in groups]
        R = [max(np.linalg.norm(centres[g] - centres[g].mean(0), axis=1) + self.radius.numpy()[g]) for g in groups]
        self.group_radius = torch.tensor(R, dtype=torch.float32)
        self.group_inv_lip = torch.tensor([float(self.inv_lip[g].min()) for g in self.groups], dtype=torch.float32)
        self._member = torch.zeros(len(groups), len(moving))
        for k, g in enumerate(groups):
            self._member[k, g] = 1.0 / len(g)  # group centre = mean of its (rigidly attached) centres

    def to(self, device) -> "CullingBounds":
        for k in ("moving", "radius", "inv_lip", "group_radius", "group_inv_lip", "_member"):
            setattr(self, k, getattr(self, k).to(device))
        self.groups = [g.to(device) for g in self.groups]
        return self

    def coarse(self, centres: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
        """``centres (B, S, dim)`` (all spheres), ``points (1|B, N, dim)`` -> ``(B, N)``: the per-link
        bound, <= the per-sphere one (valid, cheaper)."""
        c = centres[:, self.moving]
        B, N = c.shape[0], points.shape[1]
        if N == 0:
            return c.new_zeros(B, 0)
        gc = self._member.to(c) @ c  # (B, G, dim)
        lb = (torch.cdist(points, gc) - (self.group_radius + GAP_TOL)).clamp_min_(0.0).mul_(self.group_inv_lip).amin(-1)
        return lb.expand(B, N) if lb.shape[0] != B else lb

    def fine(self, centres: torch.Tensor, points: torch.Tensor, b: torch.Tensor, i: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The per-sphere bounds of the pairs ``(b, i)`` -> ``LB, UB (M,)``: ``d_c >= LB`` (> 0 when no
        sphere comes within GAP_TOL of p) and ``d_c <= UB`` (< 0 when a sphere holds p deeper than
        GAP_TOL: escaping sphere s needs ``depth_s / lip_s`` of joint motion; 0 otherwise, no bound)."""
        c = centres[:, self.moving]
        p = points[b if points.shape[0] > 1 else torch.zeros_like(b), i]  # (M, dim)
        dist = torch.linalg.vector_norm(p[:, None, :] - c[b], dim=-1)
        lb = ((dist - (self.radius + GAP_TOL)).clamp_min_(0.0) * self.inv_lip).amin(-1)
        ub = ((dist - (self.radius - GAP_TOL)).clamp_max_(0.0) * self.inv_lip).amin(-1)
        return lb, ub

    def refine(self, q: torch.Tensor, points: torch.Tensor, b: torch.Tensor, i: torch.Tensor, lb: torch.Tensor, ub: torch.Tensor):
        """Inside the float32 shell (``LB = UB = 0``: a sphere within GAP_TOL of p, none holding it deeper)
        the sphere model's answer is decided in float64 at the float32 inputs: ``LB = min_s gap_s / lip_s
        > 0`` if every gap is positive, ``UB = min_s min(gap_s, 0) / lip_s < 0`` if one is negative (the
        same bounds with no tolerance). ``q (B, dof)``; returns new ``lb, ub``."""
        shell = ((lb == 0) & (ub == 0)).nonzero(as_tuple=True)[0]
        if shell.numel() == 0:
            return lb, ub
        v = self._exact_gaps(q[b[shell]], points[b[shell] if points.shape[0] > 1 else torch.zeros_like(shell), i[shell]]) * self.inv_lip.double().to(q.device)
        lb, ub = lb.clone(), ub.clone()
        lb[shell] = v.clamp_min(0.0).amin(-1).to(lb)
        ub[shell] = v.clamp_max(0.0).amin(-1).to(ub)
        return lb, ub

    def _exact_gaps(self, q: torch.Tensor, p: torch.Tensor) -> torch.Tensor:
        """float64 gaps ``(M, S_moving)`` of ``p (M, dim)`` to the moving spheres at ``q (M, dof)``."""
        c = self._robot.spheres_3d(q.double().cpu()).to(q.device)[:, self.moving.to(q.device), : self.dim]
        return torch.linalg.vector_norm(p.double()[:, None, :] - c, dim=-1) - self.radius.double().to(q.device)

    def fine_gradient(self, robot, q: torch.Tensor, centres: torch.Tensor, p: torch.Tensor, upper: bool = False, exact=None) -> torch.Tensor:
        """``dLB/dq`` (or ``dUB/dq`` with ``upper``) ``(M, dof)`` of one pair per configuration (``q (M,
        dof)``, its sphere ``centres (M, S, dim)``, ``p (M, dim)``), where the bound is not 0: ``-n^T
        J_s / lip_s`` for the sphere s that gives it (n: unit vector c_s -> p; both bounds are
        ``(|p - c_s| - r_s -+ tol) / lip_s`` at their sphere; ``exact (M,)``: rows whose bound ``refine``
        gave, with no tolerance)."""
        J = robot.sphere_jacobian(q.double())[:, self.moving]  # (M, S', dim, dof)
        diff = p.double()[:, None, :] - centres[:, self.moving].double()
        dist = torch.linalg.vector_norm(diff, dim=-1)
        s = ((dist - self.radius.double() + (GAP_TOL if upper else -GAP_TOL)) * self.inv_lip.double()).argmin(1)
        if exact is not None and exact.any():  # a bound refined in float64 (refine): its sphere, found the same way
            s[exact] = (self._exact_gaps(q[exact], p[exact]) * self.inv_lip.double()).argmin(1)
        rows = torch.arange(len(q))
        n = diff[rows, s] / dist[rows, s, None].clamp_min(1e-12)
        return (-(n[:, None, :] @ J[rows, s])[:, 0] * self.inv_lip.double()[s, None]).to(q.dtype)
