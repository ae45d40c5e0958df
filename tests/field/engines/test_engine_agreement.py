"""Torch and compiled engines on the inputs where their rules branch: near the self-collision boundary,
on sphere surfaces (inside and out), in batches on both sides of the auto engine's switch."""

import numpy as np
import pytest
import torch

from cssdf.field import load_field
from cssdf.field.distance_field import AUTO_TORCH_BATCH
from tests.field.helpers import near_spheres


def near_self_boundary(robot, n, gen, steps=30):
    """``(n, dof)`` configurations within ~1e-8 rad of the self-collision / joint-limit boundary, on both
    sides: bisection between a colliding and a free configuration of the extended box."""
    lo, hi = robot.lower.double(), robot.upper.double()
    width = hi - lo
    out = []
    while sum(len(o) for o in out) < n:
        a = lo - 0.1 * width + 1.2 * width * torch.rand(4 * n, robot.dof, generator=gen, dtype=torch.float64)
        b = lo + width * torch.rand(4 * n, robot.dof, generator=gen, dtype=torch.float64)
        ca = torch.as_tensor(robot.self_collision(a)) | ~torch.as_tensor(robot.within_limits(a))
        cb = torch.as_tensor(robot.self_collision(b)) | ~torch.as_tensor(robot.within_limits(b))
        keep = ca != cb
        a, b, ca = a[keep], b[keep], ca[keep]
        inside, outside = torch.where(ca[:, None], a, b), torch.where(ca[:, None], b, a)
        for _ in range(steps):
            mid = 0.5 * (inside + outside)
            cm = torch.as_tensor(robot.self_collision(mid)) | ~torch.as_tensor(robot.within_limits(mid))
            inside, outside = torch.where(cm[:, None], mid, inside), torch.where(cm[:, None], outside, mid)
        side = torch.rand(len(inside), generator=gen) < 0.5
        out.append(torch.where(side[:, None], inside, outside))
    return torch.cat(out)[:n].float()


def _agree(a, b, ref, q, pts):
    """``a`` (compiled) and ``b`` (torch, the field ``ref``) answered ``q`` against ``pts`` ((N, dim) or
    (B, N, dim)). Where a tie within round-off made them pick different points, the torch engine asked
    about the compiled engine's point alone must give the compiled answer, gradient included."""
    assert torch.isfinite(a.distance).all() and torch.isfinite(b.distance).all()
    assert (a.distance - b.distance).abs().max() <= 1e-5
    same = a.index == b.index
    assert same.float().mean() >= 0.97  # a tie within round-off may pick another point
    assert torch.allclose(a.gradient[same], b.gradient[same], atol=1e-4, rtol=1e-4)
    for row in (~same).nonzero()[:, 0].tolist():
        own = pts if pts.ndim == 2 else pts[row]
        alone = ref.query(q[row], None if a.index[row] < 0 else own[a.index[row]][None])
        assert abs(float(alone.distance) - float(a.distance[row])) <= 1e-5, row
        assert torch.allclose(alone.gradient, a.gradient[row], atol=1e-4, rtol=1e-4), row


def test_torch_engine_regression_escape_finds_nothing():
    """The escape ran for a held pair and found no free configuration: the torch engine crashed."""
    f = load_field("planar2")
    q = np.array([[-1.3145638704299927, 2.4398515224456787]], np.float32)
    p = np.array([[0.9719386100769043, -2.3580071926116943]], np.float32)
    f.engine = "torch"
    a = f.query(q, p, grad=True)
    f.engine = "compiled"
    b = f.query(q, p, grad=True)
    assert np.allclose(a.distance, b.distance, atol=1e-5) and np.allclose(a.gradient, b.gradient, atol=1e-4)
    f.engine = "auto"  # a batch large enough for torch, holding that configuration
    qq = np.concatenate(
        [q, f.robot.sample_configurations(AUTO_TORCH_BATCH + 1, torch.Generator().manual_seed(0)).numpy()]
    )
    assert np.isfinite(f.query(qq, p).distance).all()


@pytest.mark.parametrize("name", ["planar2", "panda"])
def test_engines_agree_near_boundaries(fields, name):
    comp, ref = fields[name]
    robot = comp.robot
    gen = torch.Generator().manual_seed(5)
    for B in (AUTO_TORCH_BATCH - 1, AUTO_TORCH_BATCH + 2):
        q = torch.cat([near_self_boundary(robot, B // 2, gen), robot.sample_configurations(B - B // 2, generator=gen)])
        # one point per configuration on a sphere surface (inside and out) and a shared background cloud
        own = near_spheres(robot, q, gen, -0.05, 0.05)
        lo, hi = robot.workspace_bounds
        cloud = lo.float() + (hi - lo).float() * torch.rand(40, robot.workspace_dim, generator=gen)
        pts = torch.cat([own[:, None, :], cloud.expand(B, -1, -1)], 1)  # (B, 41, dim): per-configuration sets
        _agree(comp.query(q, pts), ref.query(q, pts), ref, q, pts)
        shared = torch.cat([own[:12], cloud])  # one cloud for the batch, several held points in it
        _agree(comp.query(q, shared), ref.query(q, shared), ref, q, shared)
        auto = load_field(name)
        assert np.isfinite(auto.query(q.numpy(), shared.numpy()).distance).all()


@pytest.mark.parametrize("name", ["planar2", "panda"])
def test_engines_agree_on_single_held_pairs(fields, name):
    """One configuration, one point a sphere holds, one query each: the escape runs for that pair alone
    and may find nothing (20 % of planar2's inside pairs do not converge), the case that crashed torch."""
    comp, ref = fields[name]
    robot = comp.robot
    gen = torch.Generator().manual_seed(11)
    q = torch.cat([near_self_boundary(robot, 20, gen), robot.sample_configurations(40, generator=gen)])
    p = near_spheres(robot, q, gen, -0.08, 0.0)  # inside a moving sphere, up to 8 cm deep
    for qi, pi in zip(q, p):
        _agree(comp.query(qi[None], pi[None]), ref.query(qi[None], pi[None]), ref, qi[None], pi[None])
