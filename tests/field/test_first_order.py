"""The first-order blend (field/first_order.py): the estimate is exact at the boundary, both engines give
the same values and gradients (closed form vs autograd), the gradient is the value's derivative, culling
stays exact, and bad settings are refused."""

import numpy as np
import pytest
import torch

from cssdf.errors import FileFormatError, InvalidInputError
from cssdf.build.ship import EIKONAL_SLACK, choose_estimates, field_metrics, held_out_samples
from cssdf.field import load_field
from cssdf.field.rules.first_order import Blend, estimate
from cssdf.groundtruth.oracle import Oracle
from tests.field.test_certified_signs import _configurations, _fd_checked, _near_surfaces

ON = Blend(0.4, 0.8, 0.2, 0.4)


@pytest.fixture(scope="module")
def fields():
    comp, ref = load_field("panda"), load_field("panda")
    comp.engine, ref.engine = "compiled", "torch"
    comp.blend = ref.blend = ON
    return comp, ref


def test_estimate_is_exact_to_first_order_at_the_boundary(fields):
    robot = fields[1].robot
    gen = torch.Generator().manual_seed(0)
    q = _configurations(robot, 400, gen)[:200]  # within the limits
    p = _near_surfaces(robot, q, gen, depth=0.004)
    moving = fields[1].bounds.moving
    e, _ = estimate(robot.sphere_jacobian(q)[:, moving], robot.spheres(q)[:, moving, :3], fields[1].bounds.radius, p)
    d_c, _, _ = Oracle(robot).point_distance(q.double().numpy(), p.double().numpy())
    near = np.abs(d_c) < 0.01
    assert near.sum() >= 50
    err = np.abs(e.numpy()[near] - d_c[near])
    assert np.median(err) < 1e-4 and (err < 1e-3).mean() >= 0.95  # second-order error (another sphere may hold the contact)
    assert (np.sign(e.numpy()[near]) == np.sign(d_c[near])).mean() >= 0.99


def test_engines_agree_with_the_blend(fields):
    comp, ref = fields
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
def test_blended_gradient_matches_finite_differences(fields, engine):
    field = fields[engine]
    gen = torch.Generator().manual_seed(2)
    q = _configurations(field.robot, 120, gen)[:60].double()
    p = _near_surfaces(field.robot, q.float(), gen, depth=0.3).double()[:, None, :]
    fd, g = _fd_checked(field, q, p, field.query(q, p))
    assert len(fd) >= 25 and np.allclose(fd, g, atol=3e-3)


def test_culling_stays_exact_with_the_blend(fields):
    comp, _ = fields
    gen = torch.Generator().manual_seed(3)
    q = comp.robot.sample_configurations(40, generator=gen)
    pts = torch.rand(3000, 3, generator=gen) * 1.6 - 0.8
    (full, full_stats), (cul, cul_stats) = comp.query_with_stats(q, pts, cull=False), comp.query_with_stats(q, pts)
    assert torch.equal(full.distance, cul.distance) and torch.equal(full.index, cul.index)
    assert cul_stats.evaluated <= 0.2 * full_stats.evaluated, (cul_stats, full_stats)  # most pairs culled


@pytest.mark.parametrize("spec", [(0.2, 0.1, 0.1, 0.2), (0.1, 0.2, 0.0, 0.0), (-0.1, 0.2, 0.1, 0.2), (0.1, 0.1, 0.1, 0.2)])
def test_bad_blends_are_refused(spec):
    with pytest.raises(InvalidInputError, match="first-order blend needs"):
        Blend(*spec)


def test_bad_blend_in_a_model_json():
    with pytest.raises(FileFormatError, match="'first_order' must map"):
        Blend.from_meta({"first_order": {"full": 0.1, "far": 0.2}})
    assert Blend.from_meta({}) == Blend() and not Blend().on
    assert Blend.from_meta({"first_order": ON.to_dict()}) == ON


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
