"""rules/first_order.py, the first-order blend: the blend weight and the estimate, torch vs numba on the
same inputs; the estimate is exact at the boundary, both engines give the same values and gradients
(closed form vs autograd), the gradient is the value's derivative, culling stays exact, bad settings are
refused, and the build's choice of blend keeps gradients unit."""

import numpy as np
import pytest
import torch

from cssdf.build.evaluate import EIKONAL_SLACK, choose_estimates, field_metrics, held_out_samples
from cssdf.errors import FileFormatError, InvalidInputError
from cssdf.field import load_field
from cssdf.field.engines.kernel import _pose
from cssdf.field.rules.first_order import Blend, depth_ratio, estimate, estimate_nb, weight_nb
from cssdf.groundtruth.oracle import Oracle
from cssdf.robots._fk_kernels import jacobians
from tests.field.test_certified_signs import _configurations, _fd_checked, _near_surfaces

from ..helpers import near_spheres
from .conftest import configurations

BLEND = Blend(0.4, 0.8, 0.2, 0.4)


@pytest.fixture(scope="module")
def blended():
    """The shipped panda field with ``BLEND`` on, on the compiled engine and on the torch reference path."""
    comp, ref = load_field("panda"), load_field("panda")
    comp.engine, ref.engine = "compiled", "torch"
    comp.blend = ref.blend = BLEND
    return comp, ref


def test_weight_twins_agree():
    gen = torch.Generator().manual_seed(5)
    e = (torch.rand(2000, generator=gen) - 0.5) * 2
    x = torch.rand(2000, generator=gen) - 0.3
    w = BLEND.weight(e, x)
    params = BLEND.params()
    w_nb = np.array([weight_nb(np.float32(a), np.float32(b), params)[0] for a, b in zip(e.numpy(), x.numpy())])
    assert np.allclose(w.numpy(), w_nb, atol=1e-6)
    assert (w_nb == 1).any() and (w_nb == 0).any() and ((w_nb > 0) & (w_nb < 1)).any()
    assert weight_nb(np.float32(0.1), np.float32(0.0), Blend().params())[0] == 0  # off


def test_estimate_twins_agree(packed):
    field, arrays = packed
    robot = field.robot
    q = configurations(robot, 100, 6)
    p = near_spheres(robot, q, torch.Generator().manual_seed(6), -0.03, 0.1).float()
    moving = field.bounds.moving
    e, x = estimate(
        robot.sphere_jacobian(q)[:, moving],
        robot.spheres_3d(q)[:, moving, : robot.workspace_dim],
        field.bounds.radius,
        p,
    )
    cull, kin = arrays.culling, arrays.kin
    for m in range(len(q)):
        pose = _pose(q[m].numpy(), kin, cull.moving)
        Jm = np.empty((len(cull.moving), robot.dof, 3), np.float32)
        jacobians(pose.cm, cull.moving, kin.moves, pose.R, pose.t, kin.axis, kin.revolute, Jm)
        e_nb, s = estimate_nb(p[m].numpy(), pose.cm[:, : robot.workspace_dim], Jm, cull.radius)
        assert abs(e_nb - e[m]) <= 1e-4 * max(1.0, abs(float(e[m]))), (m, e_nb, e[m])
        assert abs(depth_ratio(p[m].numpy(), pose.cm, s, cull.radius) - x[m]) <= 1e-4, m


def test_estimate_is_exact_to_first_order_at_the_boundary(blended):
    robot = blended[1].robot
    gen = torch.Generator().manual_seed(0)
    q = _configurations(robot, 400, gen)[:200]  # within the limits
    p = _near_surfaces(robot, q, gen, depth=0.004)
    moving = blended[1].bounds.moving
    e, _ = estimate(robot.sphere_jacobian(q)[:, moving], robot.spheres(q)[:, moving, :3], blended[1].bounds.radius, p)
    d_c, _, _ = Oracle(robot).point_distance(q.double().numpy(), p.double().numpy())
    near = np.abs(d_c) < 0.01
    assert near.sum() >= 50
    err = np.abs(e.numpy()[near] - d_c[near])
    assert (
        np.median(err) < 1e-4 and (err < 1e-3).mean() >= 0.95
    )  # second-order error (another sphere may hold the contact)
    assert (np.sign(e.numpy()[near]) == np.sign(d_c[near])).mean() >= 0.99


def test_engines_agree_with_the_blend(blended):
    comp, ref = blended
    gen = torch.Generator().manual_seed(1)
    q = _configurations(comp.robot, 1000, gen)[:500]
    p = _near_surfaces(comp.robot, q, gen, depth=0.3)[:, None, :]
    a, b = comp.query(q, p), ref.query(q, p)
    raw = ref.net.distance_and_gradient(q, p[:, 0])[0]
    assert ((a.distance - raw).abs() > 1e-3).float().mean() > 0.3  # the blend is at work
    assert (a.distance - b.distance).abs().max() <= 1e-5
    same = a.index == b.index
    assert same.float().mean() >= 0.99
    # float32 closed form vs float64 autograd: a rare near-tie (two spheres' estimates, a weight's end)
    # may be decided differently in round-off
    scale = b.gradient.norm(dim=1, keepdim=True).clamp_min(1.0)
    close = ((a.gradient - b.gradient) / scale).abs().amax(1) < 2e-4
    assert close[same].float().mean() >= 0.99


@pytest.mark.parametrize("engine", [0, 1])
def test_blended_gradient_matches_finite_differences(blended, engine):
    field = blended[engine]
    gen = torch.Generator().manual_seed(2)
    q = _configurations(field.robot, 120, gen)[:60].double()
    p = _near_surfaces(field.robot, q.float(), gen, depth=0.3).double()[:, None, :]
    fd, g = _fd_checked(field, q, p, field.query(q, p))
    assert len(fd) >= 25 and np.allclose(fd, g, atol=3e-3)


def test_culling_stays_exact_with_the_blend(blended):
    comp, _ = blended
    gen = torch.Generator().manual_seed(3)
    q = comp.robot.sample_configurations(40, generator=gen)
    pts = torch.rand(3000, 3, generator=gen) * 1.6 - 0.8
    (full, full_stats), (cul, cul_stats) = comp.query_with_stats(q, pts, cull=False), comp.query_with_stats(q, pts)
    assert torch.equal(full.distance, cul.distance) and torch.equal(full.index, cul.index)
    assert cul_stats.evaluated <= 0.2 * full_stats.evaluated, (cul_stats, full_stats)  # most pairs culled


@pytest.mark.parametrize(
    "spec", [(0.2, 0.1, 0.1, 0.2), (0.1, 0.2, 0.0, 0.0), (-0.1, 0.2, 0.1, 0.2), (0.1, 0.1, 0.1, 0.2)]
)
def test_bad_blends_are_refused(spec):
    with pytest.raises(InvalidInputError, match="first-order blend needs"):
        Blend(*spec)


def test_bad_blend_in_a_model_json():
    with pytest.raises(FileFormatError, match="'first_order' must map"):
        Blend.from_meta({"first_order": {"full": 0.1, "far": 0.2}})
    assert Blend.from_meta({}) == Blend() and not Blend().on
    assert Blend.from_meta({"first_order": BLEND.to_dict()}) == BLEND


def test_choose_estimates_keeps_gradients_unit(planar_data):
    field = load_field("planar2")
    blend, lines = choose_estimates(field, str(planar_data))
    assert field.blend == blend and any("Chosen" in line for line in lines)
    x, d, g = held_out_samples(field.robot, str(planar_data))
    chosen = field_metrics(field, x, d, g)
    field.blend = Blend()
    off = field_metrics(field, x, d, g)
    assert chosen.grad_norm_error <= EIKONAL_SLACK * off.grad_norm_error + 1e-9
    assert chosen.grad_similarity >= off.grad_similarity
