"""The reach filter (rules/reach.py) changes no answer of a truncated query: value, index and gradient
equal with the filter on and off, on both engines, for the inputs planners and controllers send
(neighbouring configurations: an edge, a horizon) and for the corner cases of eq. 4 it must keep."""

import numpy as np
import pytest
import torch

from cssdf import Scene
from cssdf.field import FAR, SELF
from cssdf.field.rules.reach import FILTER_FROM, ReachFilter


def _both(field, q, pts, tau, grad=True):
    field.reach_filter = False
    full = field.query(q, pts, grad=grad, max_distance=tau)
    field.reach_filter = True
    cut = field.query(q, pts, grad=grad, max_distance=tau)
    return full, cut


def _assert_same(full, cut, exact: bool):
    assert torch.equal(full.index, cut.index)
    if exact:  # the compiled engine: a row's value does not depend on the rows evaluated with it
        assert torch.equal(full.distance, cut.distance)
        assert torch.equal(full.gradient, cut.gradient)
    else:
        assert (full.distance - cut.distance).abs().max() <= 1e-6
        assert torch.allclose(full.gradient, cut.gradient, atol=1e-5)


def _edge_batches(robot, cloud, seed):
    """Edges of 20 states over 0.3 rad and horizons of 10 states 1 cm apart from free configurations near the cloud."""
    g = torch.Generator().manual_seed(seed)
    q = robot.sample_configurations(200, generator=g)
    q = q[~torch.as_tensor(robot.self_collision(q))][:6]
    out = []
    for k, q0 in enumerate(q):
        d = torch.randn(robot.dof, generator=g, dtype=q0.dtype)
        d = d / d.norm()
        span = 0.3 if k % 2 else 0.09
        n = 20 if k % 2 else 10
        out.append(torch.clamp(q0 + torch.linspace(0, span, n, dtype=q0.dtype)[:, None] * d, robot.lower, robot.upper))
    return out


@pytest.mark.parametrize("robot", ["panda", "planar2"])
@pytest.mark.parametrize("engine", ["compiled", "torch"])
@pytest.mark.parametrize("tau", [0.06, 0.35])
def test_filter_changes_no_answer(fields, robot, engine, tau):
    comp, ref = fields[robot]
    field = comp if engine == "compiled" else ref
    if robot == "panda":
        cloud = torch.as_tensor(Scene.benchmark("bookshelf_small").point_cloud(0.02)).float()
    else:
        ang = torch.linspace(0, 2 * np.pi, 400)
        cloud = torch.cat(
            [
                torch.stack([c[0] + c[2] * ang.cos(), c[1] + c[2] * ang.sin()], 1)
                for c in ((2.5, 1.0, 0.6), (-1.5, 3.0, 0.8), (0.0, -3.5, 1.0))
            ]
        ).float()
    assert len(cloud) >= FILTER_FROM
    answered = 0
    for q in _edge_batches(field.robot, cloud, seed=3):
        full, cut = _both(field, q.float(), cloud, tau)
        _assert_same(full, cut, exact=engine == "compiled")
        answered += int((full.index != FAR).sum())
    assert answered > 0  # some states lie within the truncation: the filter had something to keep


def test_corner_cases_of_eq4(fields):
    """Points colliding everywhere are kept, points outside the workspace bounds stand in as the
    sentinel, and a configuration that collides with every kept point still takes eq. 4's min over the
    whole cloud (the far points would otherwise be missing from it)."""
    comp, ref = fields["panda"]
    robot = comp.robot
    q = robot.home[None].float()
    spheres = robot.spheres(q)[0]
    hand = spheres[comp.bounds.moving[-1]]
    inside = hand[:3] + 0.3 * hand[3] * torch.tensor([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    root = spheres[0, :3][None]  # a root-link sphere: colliding in every configuration
    lo, hi = comp.point_classes.p_lower, comp.point_classes.p_upper
    g = torch.Generator().manual_seed(0)
    far = lo + (hi - lo) * torch.rand(2000, 3, generator=g)
    far = far[torch.cdist(far, spheres[:, :3]).amin(1) > 0.8][:FILTER_FROM]
    outside = hi + torch.tensor([[0.5, 0.0, 0.0]])
    for cloud in (
        torch.cat([far, inside]),
        torch.cat([inside, far, outside]),
        torch.cat([far, root]),
        torch.cat([far, outside]),
    ):
        for field, exact in ((comp, True), (ref, False)):
            full, cut = _both(field, q, cloud, 0.2)
            _assert_same(full, cut, exact)
    full, _ = _both(comp, q, torch.cat([far, inside]), 0.2)
    assert full.distance[0] < 0 and full.index[0] >= len(far)  # the colliding points decide, by the min


def test_filter_keeps_what_the_bounds_need(fields):
    """Every point the engines' per-sphere bound puts within tau + margin at some configuration of a run
    is kept for every configuration of that run."""
    comp, _ = fields["panda"]
    robot = comp.robot
    cloud = Scene.benchmark("bookshelf_small").point_cloud(0.02).astype(np.float32)
    rf = ReachFilter(comp)
    for q in _edge_batches(robot, cloud, seed=5):
        q32 = q.float().numpy()
        reached = rf.select(q32, cloud, 0.1)
        assert reached is not None and reached.runs >= 1
        c = robot.spheres(q.double())[:, comp.bounds.moving]  # (B, S_m, 4)
        gap = (
            torch.cdist(torch.as_tensor(cloud, dtype=torch.float64)[None].expand(len(q), -1, -1), c[..., :3])
            - c[..., 3][:, None, :]
        )
        bounds = comp.bounds
        speed = bounds.speeds(robot.sphere_jacobian(q.double())[:, bounds.moving])  # (B, S_m)
        lb = bounds.lower(gap, bounds.inv_lip.double(), speed[:, None, :], bounds.growth.double()).amin(
            -1
        )  # (B, N): the engines' LB
        for b in range(len(q)):
            need = set(np.flatnonzero(lb[b].numpy() <= 0.1 - 1e-4).tolist())
            kept = set(reached.index[b][reached.index[b] >= 0].tolist())
            assert need <= kept
        assert reached.points.shape[1] < len(cloud)  # and it did drop points


def test_setting_is_typed(fields):
    comp, _ = fields["panda"]
    with pytest.raises(Exception, match="reach_filter must be True or False"):
        comp.reach_filter = 1
    assert comp.reach_filter is True
    assert SELF == -1  # the sentinel's index reads as the self term's


@pytest.mark.parametrize("robot", ["panda", "planar2"])
def test_grid_twin_keeps_the_full_pass_points(fields, robot):
    """``candidates_grid_nb`` (the cloud's grid) and ``candidates_nb`` (a pass over the whole cloud) give
    the same runs and the same kept indices, in the same order, on edges near a real cloud, on a cloud
    with points outside the workspace and colliding everywhere, and at a wide truncation."""
    from cssdf.field.rules.reach import SLACK, SPREAD, candidates_grid_nb, candidates_nb

    comp, _ = fields[robot]
    rf = ReachFilter(comp)
    if robot == "panda":
        cloud = Scene.benchmark("bookshelf_small").point_cloud(0.02).astype(np.float32)
        root = comp.robot.spheres(comp.robot.home[None].float())[0, 0, :3].numpy()[None]
        hi = comp.point_classes.p_upper.numpy()[None]
        cloud = np.ascontiguousarray(np.concatenate([cloud[::2], root, hi + 0.5, cloud[1::2]]), dtype=np.float32)
    else:
        ang = np.linspace(0, 2 * np.pi, 300)
        cloud = np.concatenate(
            [
                np.stack([c[0] + c[2] * np.cos(ang), c[1] + c[2] * np.sin(ang)], 1)
                for c in ((2.5, 1.0, 0.6), (-1.5, 3.0, 0.8), (0.0, -3.5, 1.0), (0.05, 0.0, 0.01))
            ]
        ).astype(np.float32)
    compared = 0
    for limit in (0.06, 0.5):
        for q in _edge_batches(comp.robot, cloud, seed=7):
            q32 = np.ascontiguousarray(q.float().numpy())
            a = candidates_nb(
                q32, cloud, rf.kin, rf.culling, rf.classes, np.float32(limit), np.float32(SPREAD), np.float32(SLACK)
            )
            b = candidates_grid_nb(
                q32, cloud, rf.kin, rf.culling, np.float32(limit), np.float32(SPREAD), np.float32(SLACK), rf.grid(cloud)
            )
            for x, y in zip(a, b):
                np.testing.assert_array_equal(x, y)
            compared += len(a[2])
    assert compared > 0


def test_grid_follows_the_cloud_by_value(fields):
    """A caller that refills its array between calls gets the new cloud's grid, not the old one's."""
    comp, _ = fields["panda"]
    rf = ReachFilter(comp)
    cloud = Scene.benchmark("bookshelf_small").point_cloud(0.02).astype(np.float32)
    g1 = rf.grid(cloud)
    assert rf.grid(cloud.copy()) is g1  # same values: reused
    cloud[:] = cloud[::-1]
    g2 = rf.grid(cloud)
    assert g2 is not g1 and not np.array_equal(g2.order, g1.order)
