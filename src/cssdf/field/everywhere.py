"""Points that collide in every configuration (``d_c = -cap``, gradient 0), found by geometry alone.

Two kinds, one test: a point inside a sphere fixed to the base, and a point inside a sphere of the
root link for every angle of the root joint (revolute): the sphere sweeps a torus-like solid about
the joint's axis, and p stays inside for all angles iff the farthest centre position is within r:
``(rho_p + rho_c)^2 + (z_p - z_c)^2 < r^2`` (rho: distance from the axis, z: along it). A base sphere
is the case ``rho_c = z_c = 0`` with the axis through its centre. The oracle labels both ``-cap`` (no
free configuration exists); the network never learns them (docs/net.md), so the field must answer
them itself. Deeper links are not covered: their swept solids need two or more joints' motion, and a
point that stays inside those is not found here (the network answers it, as it answers any point).
"""

from __future__ import annotations

import numpy as np
import torch


class Everywhere:
    def __init__(self, robot) -> None:
        body = robot.sphere_body.numpy()
        centres = robot.spheres(robot.home[None].double().numpy())[0, :, :3]
        radius = robot.sphere_radius.double().numpy()
        origin, axis, rho, z, r = [], [], [], [], []
        for s in np.flatnonzero(body < 0):
            origin.append(centres[s]), axis.append(np.array([0.0, 0.0, 1.0])), rho.append(0.0), z.append(0.0), r.append(radius[s])
        roots = [k for k, j in enumerate(robot.chain.joints) if j.parent < 0 and j.kind == "revolute"]
        for k in roots:
            T = robot.chain.joints[k].T_parent_joint  # the root joint's frame in the base frame
            o, a = T[:3, 3], T[:3, :3] @ np.asarray(robot.chain.joints[k].axis, float)
            a = a / np.linalg.norm(a)
            for s in np.flatnonzero(body == k):
                v = centres[s] - o
                zs = float(v @ a)
                origin.append(o), axis.append(a), rho.append(float(np.linalg.norm(v - zs * a))), z.append(zs), r.append(radius[s])
        self.dim = robot.workspace_dim
        K = len(r)
        self.origin = torch.tensor(np.array(origin).reshape(K, 3), dtype=torch.float32)
        self.axis = torch.tensor(np.array(axis).reshape(K, 3), dtype=torch.float32)
        self.rho = torch.tensor(rho, dtype=torch.float32).reshape(K)
        self.z = torch.tensor(z, dtype=torch.float32).reshape(K)
        self.radius = torch.tensor(r, dtype=torch.float32).reshape(K)

    def to(self, device) -> "Everywhere":
        for k in ("origin", "axis", "rho", "z", "radius"):
            setattr(self, k, getattr(self, k).to(device))
        return self

    def mask(self, pts: torch.Tensor) -> torch.Tensor:
        """``pts (1|B, N, dim)`` -> ``(1|B, N)`` bool: collides in every configuration."""
        if len(self.radius) == 0:
            return torch.zeros(pts.shape[:2], dtype=torch.bool, device=pts.device)
        p3 = pts if self.dim == 3 else torch.cat([pts, pts.new_zeros(*pts.shape[:2], 1)], -1)
        v = p3[:, :, None, :] - self.origin  # (1|B, N, K, 3)
        zp = (v * self.axis).sum(-1)
        rho_p = (v - zp[..., None] * self.axis).norm(dim=-1)
        return ((rho_p + self.rho).square() + (zp - self.z).square() < self.radius.square()).any(-1)

    def arrays(self) -> tuple[np.ndarray, ...]:
        """``origin (K, 3), axis (K, 3), rho, z, radius (K,)`` float32 for the compiled kernel."""
        return tuple(np.ascontiguousarray(t.cpu().numpy(), dtype=np.float32) for t in (self.origin, self.axis, self.rho, self.z, self.radius))
