"""Points that collide in every configuration (``d_c = -cap``, gradient 0), found by geometry alone.

Two kinds, one test: a point inside a sphere fixed to the base, and a point inside a sphere of the
root link for every angle of the root joint (revolute): the sphere sweeps a torus-like solid about
the joint's axis, and p stays inside for all angles iff the farthest centre position is within r:
``(rho_p + rho_c)^2 + (z_p - z_c)^2 < r^2`` (rho: distance from the axis, z: along it). A base sphere
is the case ``rho_c = z_c = 0`` with the axis through its centre. The oracle labels both ``-cap`` (no
free configuration exists); the network never learns them (docs/net.md), so the field must answer
them itself. The oracle's test (``root_sweep_arrays``, ``_drivers.collides_everywhere``) is exact and
wider: the root link's spheres together, each holding p over an arc of root angles, must cover the
whole circle (points near the shoulder axis that several spheres hold in turn). The field's test is
the single-sphere case of it, so it claims no point the oracle does not. Deeper links are not
covered: their swept solids need two or more joints' motion, and a point that stays inside those is
not found here (the network answers it, as it answers any point).
"""

from __future__ import annotations

import numpy as np
import torch

from .._arrays import contiguous_f32
from ..robots._fast_spheres import count_inside


def _home_centres3(robot) -> np.ndarray:
    """``(S, 3)`` sphere centres at home, float64; a planar robot's in its plane z = 0 (``spheres`` gives
    ``(x, y, r)`` for it: its third column is the radius, not z)."""
    s = robot.spheres(robot.home[None].double().numpy())[0]
    c = s[:, : robot.workspace_dim]
    return np.pad(c, ((0, 0), (0, 3 - robot.workspace_dim)))


def _root_link_spheres(robot, centres: np.ndarray):
    """Per revolute root joint, its origin ``o`` and unit axis ``a`` (base frame) and, per sphere of the
    link it moves, ``(s, v)``: the sphere index and its home centre relative to ``o``."""
    body = robot.sphere_body.numpy()
    for k, j in enumerate(robot.chain.joints):
        if j.parent >= 0 or j.kind != "revolute":
            continue
        T = j.T_parent_joint  # the root joint's frame in the base frame
        a = T[:3, :3] @ np.asarray(j.axis, float)
        yield T[:3, 3], a / np.linalg.norm(a), [(s, centres[s] - T[:3, 3]) for s in np.flatnonzero(body == k)]


class Everywhere:
    """``fixed_links=False`` (the default of the field): the spheres of links that no joint moves are the
    robot's mount, not checked against obstacles (MoveIt's allowed-collision convention for the
    mounting: docs/robots.md, "Mounts"), so only the root-link rule remains; ``True`` adds them."""

    def __init__(self, robot, fixed_links: bool = False) -> None:
        body = robot.sphere_body.numpy()
        centres = _home_centres3(robot)
        radius = robot.sphere_radius.double().numpy()
        origin, axis, rho, z, r = [], [], [], [], []
        for s in np.flatnonzero(body < 0) if fixed_links else ():
            (
                origin.append(centres[s]),
                axis.append(np.array([0.0, 0.0, 1.0])),
                rho.append(0.0),
                z.append(0.0),
                r.append(radius[s]),
            )
        for o, a, members in _root_link_spheres(robot, centres):
            for s, v in members:
                zs = float(v @ a)
                (
                    origin.append(o),
                    axis.append(a),
                    rho.append(float(np.linalg.norm(v - zs * a))),
                    z.append(zs),
                    r.append(radius[s]),
                )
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
        """``origin (K, 3), axis (K, 3), rho, z, radius (K,)`` float32 for the compiled query kernel."""
        return tuple(contiguous_f32(t) for t in (self.origin, self.axis, self.rho, self.z, self.radius))


class FixedLinkSpheres:
    """The spheres of the links no joint moves (``body < 0``): which points they hold, to count the points
    a field with ``fixed_links=False`` sets aside. One bounding sphere first, so a cloud far from the
    base costs one pass."""

    def __init__(self, robot) -> None:
        fixed = np.flatnonzero(robot.sphere_body.numpy() < 0)
        dim = robot.workspace_dim
        c = _home_centres3(robot)[fixed, :dim]
        r = robot.sphere_radius.double().numpy()[fixed]
        self.centre = torch.tensor(c.mean(0) if len(fixed) else np.zeros(dim), dtype=torch.float32)
        self.reach = float((np.linalg.norm(c - self.centre.double().numpy(), axis=1) + r).max()) if len(fixed) else -1.0
        self.centres = torch.tensor(c, dtype=torch.float32)
        self.radius = torch.tensor(r, dtype=torch.float32)

    def to(self, device) -> "FixedLinkSpheres":
        for k in ("centre", "centres", "radius"):
            setattr(self, k, getattr(self, k).to(device))
        return self

    def count(self, pts: torch.Tensor) -> int:
        """``pts (1|B, N, dim)`` -> how many points lie strictly inside a fixed-link sphere."""
        if self.reach < 0 or pts.numel() == 0:
            return 0
        if pts.device.type == "cpu":  # one compiled pass (a hot path: every query counts)
            flat = np.ascontiguousarray(pts.reshape(-1, pts.shape[-1]).numpy(), dtype=np.float32)
            return int(
                count_inside(
                    flat, self.centre.numpy(), np.float32(self.reach), self.centres.numpy(), self.radius.numpy()
                )
            )
        return self._count_torch(pts)

    def _count_torch(self, pts: torch.Tensor) -> int:
        """``count`` on any device (the compiled twin's reference: tests/groundtruth/test_everywhere.py)."""
        near = pts[(pts - self.centre).square().sum(-1) < self.reach**2]  # (M, dim)
        if near.numel() == 0:
            return 0
        return int(((near[:, None, :] - self.centres).square().sum(-1) < self.radius.square()).any(-1).sum())


def root_sweep_arrays(robot) -> tuple[np.ndarray, ...]:
    """The root link's spheres about the root joint (revolute), float64 for the oracle's kernels:
    ``origin (K, 3), axis (K, 3), e1 (K, 3)`` (a unit vector normal to the axis), ``rho, z, radius,
    phase (K,)`` (the centre's angle about the axis from e1, at home). Sphere k holds p at the root-joint
    offsets ``t`` with ``cos(phase_k + t - phi_p) > (rho_p^2 + rho_k^2 + (z_p - z_k)^2 - r_k^2) /
    (2 rho_p rho_k)``: an arc of ``t``; p collides for every root angle iff the arcs cover the circle."""
    radius = robot.sphere_radius.double().numpy()
    rows = []
    for o, a, members in _root_link_spheres(robot, _home_centres3(robot)):
        e1 = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(a, e1)
        for s, v in members:
            zs = float(v @ a)
            w = v - zs * a
            rows.append((o, a, e1, float(np.linalg.norm(w)), zs, radius[s], float(np.arctan2(w @ e2, w @ e1))))
    K = len(rows)
    vec = [np.array([r[i] for r in rows], dtype=np.float64).reshape(K, 3) for i in range(3)]
    sca = [np.array([r[i] for r in rows], dtype=np.float64).reshape(K) for i in range(3, 7)]
    return tuple(np.ascontiguousarray(x) for x in vec + sca)
