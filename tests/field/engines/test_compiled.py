"""The compiled CPU engine against the torch reference path (same rules, same answers)."""

import numpy as np
import pytest
import torch

from cssdf.errors import InvalidInputError
from cssdf.field import load_field
from cssdf.field.rules.first_order import Blend
from tests.field.helpers import central_differences, near_spheres


def _near_spheres(robot, q, gen, spread=0.15):
    """One point per configuration just outside a random moving sphere: where the bound can decide."""
    return near_spheres(robot, q, gen, 0.0, spread)


def _agree(a, b):
    assert (a.distance - b.distance).abs().max() <= 1e-5
    same = a.index == b.index
    assert same.float().mean() >= 0.99  # a tie within round-off may pick another point
    assert torch.allclose(a.gradient[same], b.gradient[same], atol=1e-4, rtol=1e-4)


@pytest.mark.parametrize("name", ["panda", "planar2"])
def test_compiled_matches_torch_on_random_clouds(fields, name):
    comp, ref = fields[name]
    robot = comp.robot
    gen = torch.Generator().manual_seed(0)
    q = robot.sample_configurations(64, generator=gen)
    lo, hi = robot.workspace_bounds
    pts = (
        lo.float()
        + (hi - lo).float() * torch.rand(500, robot.workspace_dim, generator=gen) * 1.1
        - 0.05 * (hi - lo).float()
    )
    for cull in (True, False):
        _agree(comp.query(q, pts, cull=cull), ref.query(q, pts, cull=cull))
    _agree(comp.query(q[:3], pts), ref.query(q[:3], pts))  # the serial kernel (B < 4)


def test_bound_decided_gradient_matches_torch():
    comp, ref = load_field("panda"), load_field("panda")
    comp.engine, ref.engine = "compiled", "torch"
    comp.blend = ref.blend = Blend()  # the shipped blend's estimate is >= LB near the robot: LB rarely lifts it
    gen = torch.Generator().manual_seed(1)
    q = comp.robot.sample_configurations(800, generator=gen)
    pts = _near_spheres(comp.robot, q, gen)[:, None, :]
    a, b = comp.query(q, pts), ref.query(q, pts)
    rows = torch.arange(len(q))
    speed = ref.bounds.speeds(ref.robot.sphere_jacobian(q)[:, ref.bounds.moving])
    lb, _ = ref.bounds.fine(ref.robot.spheres_3d(q)[..., :3], pts, rows, torch.zeros_like(rows), speed)
    lifted = (b.index >= 0) & (lb > 0) & ((b.distance - lb).abs() < 1e-6)  # the lower bound is the value
    assert lifted.sum() >= 20  # the case exists in this sample
    _agree(a, b)
    assert torch.allclose(a.gradient[lifted], b.gradient[lifted], atol=1e-5)


def test_compiled_gradient_matches_finite_differences(fields):
    comp, _ = fields["panda"]
    gen = torch.Generator().manual_seed(2)
    q = comp.robot.sample_configurations(30, generator=gen).double()
    pts = _near_spheres(comp.robot, q.float(), gen).double()
    res = comp.query(q, pts[:, None])
    fd, idx = central_differences(comp, q, pts[:, None], (1e-3, 5e-4))  # one query for every step
    # a kink or jump within h has no derivative: another deciding point, eq. 3 switching, or a bound
    # taking over (the upper bound starts where a sphere takes p in: the value jumps there by the
    # network's error, docs/query.md)
    smooth = (idx == res.index.numpy()[None, :, None, None]).all(axis=(0, 2, 3)) & (np.abs(fd[0] - fd[1]).max(1) < 5e-3)
    smooth &= res.distance.numpy() != -comp.cap
    checked = int(smooth.sum())
    assert np.allclose(fd[0][smooth], res.gradient.numpy()[smooth], atol=3e-3)
    assert checked >= 15


def test_self_term_and_special_points(fields):
    comp, ref = fields["panda"]
    q = comp.robot.sample_configurations(8, generator=torch.Generator().manual_seed(3))
    base = comp.point_classes.everywhere.origin[0]
    special = torch.stack(
        [base, torch.tensor([9.0, 9.0, 9.0]), base + 0.01]
    )  # inside a base sphere, outside the bounds
    for pts in (None, torch.zeros(0, 3), special):
        _agree(comp.query(q, pts), ref.query(q, pts))
    res = comp.query(q, special)
    assert ((res.index == -1) | (res.index == 0) | (res.index == 2)).all()


def test_per_configuration_sets_match_torch(fields):
    comp, ref = fields["panda"]
    gen = torch.Generator().manual_seed(4)
    q = comp.robot.sample_configurations(6, generator=gen)
    sets = torch.rand(6, 40, 3, generator=gen) * 1.2 - 0.6
    _agree(comp.query(q, sets), ref.query(q, sets))


def test_engine_choice_is_validated():
    field = load_field("planar2")
    with pytest.raises(InvalidInputError, match="unknown engine 'fast'; valid: auto, compiled, torch"):
        field.engine = "fast"
    assert field.engine == "auto"


@pytest.mark.parametrize("activation, batch_norm", [("relu", True), ("softplus", False), ("silu", True)])
def test_compiled_matches_torch_for_every_activation(panda, activation, batch_norm):
    """The paper's configuration (ReLU, batch norm folded into the linear layers) and the others, on an
    untrained network with random batch-norm statistics; width 18 exercises the kernel's columns beyond
    a multiple of 4."""
    from cssdf.field import DistanceField
    from cssdf.net import CSSDFNet, NetConfig

    torch.manual_seed(0)
    model = CSSDFNet(
        NetConfig.for_robot(panda, width=18, depth=2, activation=activation, batch_norm=batch_norm, dropout=0.0)
    )
    for m in model.modules():
        if isinstance(m, torch.nn.BatchNorm1d):
            m.running_mean.uniform_(-0.5, 0.5), m.running_var.uniform_(0.5, 2.0), m.weight.data.uniform_(0.5, 1.5)
    comp, ref = DistanceField(model, panda, engine="compiled"), DistanceField(model, panda, engine="torch")
    gen = torch.Generator().manual_seed(5)
    q = panda.sample_configurations(16, generator=gen)
    pts = torch.rand(300, 3, generator=gen) * 1.6 - 0.8
    for cull in (True, False):
        _agree(comp.query(q, pts, cull=cull), ref.query(q, pts, cull=cull))


def test_cloud_split_between_threads_is_bit_identical(monkeypatch):
    """A small batch against a large cloud runs its even and odd points on two threads: the same answers
    as one call, bit for bit, free and colliding configurations alike (these answered again whole)."""
    from cssdf import Scene
    from cssdf.field.engines import compiled

    torch.set_num_threads(2)
    field = load_field("panda")
    field.engine = "compiled"
    cloud = torch.as_tensor(Scene.benchmark("bookshelf_small").point_cloud(0.01))
    assert len(cloud) >= compiled.SPLIT_FROM
    gen = torch.Generator().manual_seed(12)
    q = field.robot.sample_configurations(60, generator=gen)
    split = [field.query_with_stats(q[k : k + 1 + k % 3], cloud) for k in range(0, 60, 3)]  # batches of 1-3
    monkeypatch.setattr(compiled, "SPLIT_FROM", 10**9)
    whole = [field.query_with_stats(q[k : k + 1 + k % 3], cloud) for k in range(0, 60, 3)]
    for (a, sa), (b, sb) in zip(split, whole):
        assert (
            torch.equal(a.distance, b.distance)
            and torch.equal(a.index, b.index)
            and torch.equal(a.gradient, b.gradient)
        )
    assert any(bool((a.distance < 0).any()) for a, _ in split) and any(bool((a.distance > 0).all()) for a, _ in split)


def test_a_filtered_cloud_splits_too_with_the_same_answers(monkeypatch):
    """A truncated query's reach-filtered cloud splits between two threads from SPLIT_FILTERED_FROM points:
    the same answers as one call, bit for bit."""
    from cssdf import Scene
    from cssdf.field.engines import compiled

    torch.set_num_threads(2)
    field = load_field("panda")
    field.engine = "compiled"
    cloud = torch.as_tensor(Scene.benchmark("bookshelf_small").point_cloud(0.02))
    q = field.robot.sample_configurations(200, generator=torch.Generator().manual_seed(13))
    q = q[~torch.as_tensor(field.robot.self_collision(q))][:40]
    splits = []
    real = compiled.CompiledQuery._split_cloud
    monkeypatch.setattr(
        compiled.CompiledQuery, "_split_cloud", lambda self, *a: splits.append(a[2].shape[1]) or real(self, *a)
    )
    for self_term in (True, False):
        split = [field.query(q[k : k + 2], cloud, max_distance=0.4, self_term=self_term) for k in range(0, 40, 2)]
        with monkeypatch.context() as m:
            m.setattr(compiled, "SPLIT_FILTERED_FROM", 10**9)
            whole = [field.query(q[k : k + 2], cloud, max_distance=0.4, self_term=self_term) for k in range(0, 40, 2)]
        for a, b in zip(split, whole):
            assert (
                torch.equal(a.distance, b.distance)
                and torch.equal(a.index, b.index)
                and torch.equal(a.gradient, b.gradient)
            )
    assert len(splits) >= 10 and max(splits) < len(cloud) and min(splits) >= compiled.SPLIT_FILTERED_FROM
