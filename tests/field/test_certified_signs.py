"""The certified bounds that give every field answer the sphere model's sign (docs/query.md,
"Certified signs"): the self term's interval and the point term's upper bound contain the exact
values, the field's sign equals the sphere model's, and where a bound decides, its gradient is the
derivative of the value."""

import numpy as np
import pytest
import torch

from cssdf.field.rules.culling import GAP_TOL
from cssdf.field.rules.escape import Escape
from cssdf.groundtruth._drivers import EVERYWHERE
from cssdf.groundtruth.oracle import Oracle
from tests.field.helpers import central_differences, near_spheres


def _configurations(robot, n, gen, spread=0.3):
    """Half within the limits, half up to ``spread`` rad beyond them (self-colliding ones among both)."""
    lo, hi = robot.lower.float(), robot.upper.float()
    u = torch.rand(n, robot.dof, generator=gen)
    wide = lo - spread + (hi - lo + 2 * spread) * u
    return torch.where(torch.arange(n)[:, None] < n // 2, lo + (hi - lo) * u, wide)


def _near_surfaces(robot, q, gen, depth=0.03):
    """One point per configuration within ``depth`` of a random moving sphere's surface, inside or out."""
    return near_spheres(robot, q, gen, -depth, depth)


def _exact_sign_known(field, q, p):
    """``colliding, decided (B,)``: the sphere model's answer and whether every sphere and pair is
    more than 2 GAP_TOL from touching (else float32 may not decide it)."""
    robot = field.robot
    sph = robot.spheres(q.double())
    moving = robot.sphere_body >= 0
    gap = torch.linalg.vector_norm(sph[:, :, :-1] - p.double()[:, None, :], dim=-1) - sph[:, :, -1]
    gap = gap[:, moving]
    i, j = robot.self_collision_pairs[:, 0], robot.self_collision_pairs[:, 1]
    pair = torch.linalg.vector_norm(sph[:, i, :-1] - sph[:, j, :-1], dim=-1) - sph[:, i, -1] - sph[:, j, -1]
    lo, hi = robot.lower.double(), robot.upper.double()
    outside = ((q.double() < lo) | (q.double() > hi)).any(1)
    fixed = field.point_classes.everywhere.mask(p[:, None, :].float())[:, 0]
    colliding = outside | (pair < 0).any(1) | (gap < 0).any(1) | fixed
    margin = torch.minimum((q.double() - lo).abs().amin(1), (hi - q.double()).abs().amin(1))
    decided = (gap.abs().amin(1) > 2 * GAP_TOL) & (pair.abs().amin(1) > 2 * GAP_TOL) & (margin > 1e-4)
    return colliding, decided


def _self_contacts(robot, n, gen, step=5e-7):
    """Configurations within the limits a few float32 ulps either side of self-contact (gap changes of
    ~1e-6 m, inside the GAP_TOL shell): bisection between a self-colliding and a free configuration,
    then ``step`` rad along the segment each way."""
    q = robot.sample_configurations(20 * n, generator=gen).double()
    hit = torch.as_tensor(robot.spheres_and_self_collision(q.numpy())[1])
    m = int(min(hit.sum(), (~hit).sum(), n))
    a, b = q[hit][:m], q[~hit][:m]
    u = (b - a) / (b - a).norm(dim=1, keepdim=True)
    for _ in range(40):
        mid = (a + b) / 2
        h = torch.as_tensor(robot.spheres_and_self_collision(mid.numpy())[1])
        a, b = torch.where(h[:, None], mid, a), torch.where(h[:, None], b, mid)
    return torch.cat([a - step * u, b + step * u]).float()


@pytest.mark.parametrize("name", ["panda", "planar2"])
@pytest.mark.parametrize("engine", ["compiled", "torch"])
def test_the_float32_shell_is_decided_in_float64(fields, name, engine):
    """Within GAP_TOL of touching, float32 geometry cannot decide; the field decides it in float64 at the
    float32 inputs (culling.refine, self_bounds.py), so even there its sign is the sphere model's."""
    field = fields[name][0 if engine == "compiled" else 1]
    robot = field.robot
    gen = torch.Generator().manual_seed(7)
    q = _configurations(robot, 1200, gen)[:600]  # within the limits
    p = near_spheres(robot, q, gen, -5e-6, 5e-6)
    sph = robot.spheres(q.double())
    gap = torch.linalg.vector_norm(sph[:, :, :-1] - p.double()[:, None, :], dim=-1) - sph[:, :, -1]
    gap = gap[:, robot.sphere_body >= 0]  # the field leaves the fixed links (the mount) out by default
    in_shell = gap.abs().amin(1) < GAP_TOL
    assert in_shell.float().mean() > 0.9
    point_hit = (gap < 0).any(1) | field.point_classes.everywhere.mask(p[:, None, :])[:, 0]
    self_hit = torch.as_tensor(robot.spheres_and_self_collision(q.double().numpy())[1])
    res = field.query(q, p[:, None, :])
    assert ((res.distance < 0) == (point_hit | self_hit)).all()
    qs = _self_contacts(robot, 100, gen)
    assert len(qs) >= 40
    truth = torch.as_tensor(robot.spheres_and_self_collision(qs.double().numpy())[1])
    assert truth.any() and (~truth).any()
    assert ((field.query(qs).distance < 0) == truth).all()


@pytest.mark.parametrize("name", ["panda", "planar2"])
def test_self_interval_contains_the_exact_self_term(fields, name):
    field = fields[name][1]
    robot = field.robot
    q = _configurations(robot, 300, torch.Generator().manual_seed(0))
    d, _, _ = Oracle(robot).self_distance(q.double().numpy())
    centres = robot.spheres_3d(q)[..., : robot.workspace_dim]
    lo, hi = (t.double().numpy() for t in field.self_bounds.interval(q, centres))
    assert (d >= lo - 1e-5).all() and (d <= hi + 1e-5).all()
    decided = (hi < 0) | (lo > 0)
    assert decided.mean() >= 0.98
    assert (np.sign(d[decided]) == np.where(hi[decided] < 0, -1, 1)).all()


def test_point_bounds_contain_the_exact_term(fields):
    """UB (a sphere holds p) and LB (with each sphere's speed at q, rules/culling.py) against the exact
    oracle's d_c at the same pairs."""
    field = fields["panda"][1]
    robot = field.robot
    gen = torch.Generator().manual_seed(1)
    q = _configurations(robot, 400, gen)[:200]  # within the limits
    p = _near_surfaces(robot, q, gen)
    centres = robot.spheres_3d(q)[..., :3]
    rows = torch.arange(len(q))
    speed = field.bounds.speeds(robot.sphere_jacobian(q)[:, field.bounds.moving])
    lb, ub = field.bounds.fine(centres, p[:, None, :], rows, torch.zeros_like(rows), speed)
    inside, outside = ub < 0, lb > 0
    assert inside.sum() >= 60 and outside.sum() >= 40 and (lb[inside] == 0).all()
    asked = inside | outside
    d_c, _, status = Oracle(robot).point_distance(q[asked].double().numpy(), p[asked].double().numpy())
    known = ~np.isnan(d_c)  # NaN: no free configuration verified (points near the shoulder axis)
    assert known.mean() >= 0.9
    known &= status != EVERYWHERE  # inside a base-fixed sphere: the point classes decide it, not the bounds
    up, low = inside[asked].numpy() & known, outside[asked].numpy() & known
    assert (d_c[up] <= ub[asked].double().numpy()[up] + 1e-6).all()
    assert (d_c[low] >= lb[asked].double().numpy()[low] - 1e-6).all() and low.sum() >= 36


@pytest.mark.parametrize("name", ["panda", "planar2"])
@pytest.mark.parametrize("engine", ["compiled", "torch"])
def test_field_sign_is_the_sphere_models(fields, name, engine):
    field = fields[name][0 if engine == "compiled" else 1]
    gen = torch.Generator().manual_seed(2)
    q = _configurations(field.robot, 600, gen)
    p = _near_surfaces(field.robot, q, gen)
    colliding, decided = _exact_sign_known(field, q, p)
    assert decided.float().mean() >= 0.9
    res = field.query(q, p[:, None, :])
    assert ((res.distance < 0) == colliding)[decided].all()
    assert ((field.pointwise(q, p[:, None, :])[:, 0] < 0) == colliding)[decided].all()


def _fd_checked(field, q, p, res, h=1e-3):
    """Central differences of the value at steps h and h/2 where both agree (no kink or jump within
    h: another deciding point or sphere, a bound taking over) -> (fd, analytic) rows. One query."""
    fd, idx = central_differences(field, q, p, (h, h / 2))
    index = torch.as_tensor(res.index).numpy()
    smooth = (idx == index[None, :, None, None]).all(axis=(0, 2, 3)) & (np.abs(fd[0] - fd[1]).max(1) < 2e-3)
    return fd[1][smooth], torch.as_tensor(res.gradient).numpy()[smooth]


@pytest.mark.parametrize("engine", ["compiled", "torch"])
def test_bound_decided_gradients_match_finite_differences(fields, engine):
    field = fields["panda"][0 if engine == "compiled" else 1]
    field.escape, shipped = Escape(), field.escape  # the escape would replace the bound where a sphere holds p
    try:
        _check_bound_gradients(field)
    finally:
        field.escape = shipped


def _check_bound_gradients(field):
    robot = field.robot
    gen = torch.Generator().manual_seed(3)
    q = _configurations(robot, 400, gen).double()
    # the self term alone, where its interval moved the network
    res = field.query(q)
    raw = field.net.distance_and_gradient(q.float(), field.virtual_point.expand(len(q), -1))[0]
    clamped = (res.distance - raw.double()).abs() > 1e-4
    assert clamped.sum() >= 20
    sel = clamped.nonzero()[:25, 0]
    fd, g = _fd_checked(field, q[sel], None, field.query(q[sel]))
    assert len(fd) >= 10 and np.allclose(fd, g, atol=3e-3)
    # a point held by a sphere, where its upper bound lowered the network
    qi = q[: len(q) // 2]
    p = _near_surfaces(robot, qi.float(), gen).double()
    res = field.query(qi, p[:, None, :])
    raw = field.net.distance_and_gradient(qi.float(), p.float())[0].double()
    lowered = (res.index == 0) & (res.distance < raw - 1e-4)
    assert lowered.sum() >= 10
    sel = lowered.nonzero()[:25, 0]
    fd, g = _fd_checked(field, qi[sel], p[sel, None, :], field.query(qi[sel], p[sel, None, :]))
    assert len(fd) >= 5 and np.allclose(fd, g, atol=3e-3)


@pytest.mark.parametrize("name", ["panda", "planar2"])
def test_gap_tolerance_covers_float32_geometry(fields, name):
    robot = fields[name][1].robot
    q = _configurations(robot, 5000, torch.Generator().manual_seed(4)).double()
    err = (robot.spheres_3d(q)[..., :3] - robot.spheres_3d(q.float())[..., :3].double()).norm(dim=-1)
    assert err.max() < GAP_TOL / 10


@pytest.mark.parametrize("engine", ["compiled", "torch"])
def test_self_term_is_exact_outside_the_limits_where_the_box_point_is_free(fields, engine):
    """Outside the limits the nearest configuration of the box is clip(q); where it is free of
    self-collision it is the nearest free configuration, so d_s = -|q - clip(q)| (self_bounds.py)."""
    field = fields["panda"][0 if engine == "compiled" else 1]
    robot = field.robot
    q = _configurations(robot, 600, torch.Generator().manual_seed(8))[300:]  # up to 0.3 rad outside
    lo, hi = robot.lower.float(), robot.upper.float()
    clip = torch.minimum(torch.maximum(q, lo), hi)
    outside = (q != clip).any(1)
    free = ~torch.as_tensor(robot.spheres_and_self_collision(clip.double().numpy())[1])
    sel = outside & free
    assert sel.sum() >= 50
    res = field.query(q[sel])
    assert torch.allclose(res.distance, -(q[sel] - clip[sel]).norm(dim=1), atol=1e-6)
    assert torch.allclose(
        res.gradient, -(q[sel] - clip[sel]) / (q[sel] - clip[sel]).norm(dim=1, keepdim=True), atol=1e-5
    )
    d, _, _ = Oracle(robot).self_distance(q[sel][:40].double().numpy())
    assert np.allclose(d, res.distance[:40].double().numpy(), atol=1e-5)
