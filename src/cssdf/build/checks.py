"""Checks a build runs on its field before shipping it: the certified-sign check and latency.

``sign_check``: the field's sign against the sphere model's own on configurations half inside the
joint limits and half up to 0.3 rad beyond, each with a point near a random moving sphere's surface
(within 3 cm either side) — where signs are hard. Only samples decided outside the ``GAP_TOL``
shell, with the point outside the base-fixed spheres (set aside by the field by design), count
(docs/query.md, "Certified signs"); there the field must never call a colliding
configuration free (``missed`` must be 0).

``latency``: what one query of a free configuration near an obstacle costs with 1e3 points (distance
and gradient), on the inputs a planner meets: a 0.6 m x 0.6 m plate of 1 000 points at half the
robot's reach in front of it and below its shoulder, configurations drawn inside the limits and kept
where the field calls them free and the plate decides within 0.05-0.3 rad.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

import numpy as np
import torch

from ..field.rules.culling import GAP_TOL


@dataclass(frozen=True)
class SignCheck:
    samples: int
    decided: int
    colliding: int
    missed: int  # sphere model colliding, field >= 0: must be 0
    false_alarms: int  # sphere model free, field < 0

    def to_dict(self) -> dict:
        return asdict(self)


def _near_sphere_points(robot, q: torch.Tensor, gen: torch.Generator, depth: float) -> torch.Tensor:
    sph = robot.spheres(q.double())
    moving = torch.nonzero(robot.sphere_body >= 0)[:, 0]
    pick = moving[torch.randint(len(moving), (len(q),), generator=gen)]
    s = sph[torch.arange(len(q)), pick]
    u = torch.randn(len(q), robot.workspace_dim, generator=gen, dtype=torch.float64)
    u = u / u.norm(dim=1, keepdim=True)
    r = s[:, -1] + (2 * torch.rand(len(q), generator=gen, dtype=torch.float64) - 1) * depth
    return s[:, :-1] + u * r.clamp_min(0)[:, None]


def sign_check(field, samples: int = 20_000, seed: int = 0, spread: float = 0.3, depth: float = 0.03) -> SignCheck:
    robot = field.robot
    gen = torch.Generator().manual_seed(seed)
    lo, hi = robot.lower.double(), robot.upper.double()
    u = torch.rand(samples, robot.dof, generator=gen, dtype=torch.float64)
    q = torch.where(
        torch.arange(samples)[:, None] < samples // 2, lo + (hi - lo) * u, lo - spread + (hi - lo + 2 * spread) * u
    )
    q = q.float().double()  # the field is asked at float32 inputs
    p = _near_sphere_points(robot, q, gen, depth).float().double()
    sph = robot.spheres(q)
    gap = torch.linalg.vector_norm(sph[:, :, :-1] - p[:, None, :], dim=-1) - sph[:, :, -1]
    moving = robot.sphere_body >= 0
    on_base = (gap[:, ~moving] < 2 * GAP_TOL).any(1) if (~moving).any() else torch.zeros(samples, dtype=torch.bool)
    gap = gap[:, moving]
    i, j = robot.self_collision_pairs[:, 0], robot.self_collision_pairs[:, 1]
    pair = torch.linalg.vector_norm(sph[:, i, :-1] - sph[:, j, :-1], dim=-1) - sph[:, i, -1] - sph[:, j, -1]
    outside = ((q < lo) | (q > hi)).any(1)
    colliding = outside | (gap < 0).any(1) | ((pair < 0).any(1) if pair.numel() else torch.zeros_like(outside))
    limit_margin = torch.minimum((q - lo).abs().amin(1), (hi - q).abs().amin(1))
    pair_margin = pair.abs().amin(1) if pair.numel() else torch.full_like(limit_margin, np.inf)
    # a point inside a base-fixed sphere is the robot's own base as a camera sees it: the field sets it
    # aside by design (docs/query.md), so such samples are not sign-checked
    decided = (gap.abs().amin(1) > 2 * GAP_TOL) & (pair_margin > 2 * GAP_TOL) & (limit_margin > 1e-4) & ~on_base
    d = torch.cat(
        [
            field.query(q[k : k + 4096].float(), p[k : k + 4096, None].float(), grad=False).distance
            for k in range(0, samples, 4096)
        ]
    )
    free = d >= 0
    return SignCheck(
        samples=samples,
        decided=int(decided.sum()),
        colliding=int((colliding & decided).sum()),
        missed=int((colliding & free & decided).sum()),
        false_alarms=int((~colliding & ~free & decided).sum()),
    )


@dataclass(frozen=True)
class Latency:
    points: int
    configurations: int
    median_ms: float
    p90_ms: float
    eager_median_ms: float  # the same queries with culling off (every point through the network)

    def to_dict(self) -> dict:
        return asdict(self)


def plate(robot, points: int = 1000) -> torch.Tensor:
    """``(points, 3)``: the latency check's obstacle (module doc), in the robot's base frame."""
    lo, hi = robot.workspace_bounds[0].double(), robot.workspace_bounds[1].double()
    reach = float((hi[:2] - lo[:2]).max()) / 2
    side = int(np.ceil(np.sqrt(points)))
    g = torch.linspace(-0.3, 0.3, side, dtype=torch.float64)
    xy = torch.stack(torch.meshgrid(g, g, indexing="ij"), -1).reshape(-1, 2)[:points]
    z = torch.full(
        (len(xy), 1), float(robot.spheres(robot.home[None].double())[0, :, 2].mean()) - 0.1, dtype=torch.float64
    )
    return torch.cat([xy + torch.tensor([0.5 * reach, 0.0], dtype=torch.float64), z], 1).float()


def latency(field, configurations: int = 30, repeats: int = 5, seed: int = 0) -> Latency | None:
    robot = field.robot
    if robot.workspace_dim != 3:
        return None
    cloud = plate(robot)
    gen = torch.Generator().manual_seed(seed)
    q = robot.sample_configurations(40 * configurations, generator=gen).float()
    res = field.query(q, cloud, grad=False)
    keep = (res.distance > 0.05) & (res.distance < 0.3) & (res.index >= 0)
    q = q[keep][:configurations]
    if len(q) == 0:
        return None
    field.query(q[:1], cloud)  # warm-up

    def timed(cull: bool) -> list[float]:
        out = []
        for qi in q:
            best = np.inf
            for _ in range(repeats):
                t0 = time.perf_counter()
                field.query(qi[None], cloud, cull=cull)
                best = min(best, time.perf_counter() - t0)
            out.append(1e3 * best)
        return out

    ours, eager = timed(True), timed(False)
    return Latency(
        points=len(cloud),
        configurations=len(q),
        median_ms=float(np.median(ours)),
        p90_ms=float(np.percentile(ours, 90)),
        eager_median_ms=float(np.median(eager)),
    )


__all__ = ["SignCheck", "sign_check", "Latency", "latency", "plate"]
