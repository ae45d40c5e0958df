"""field/distance_field.py: typed results, live settings, and a model that changes takes effect."""

import numpy as np
import pytest
import torch

from cssdf.errors import InvalidInputError
from cssdf.field import SELF, Blend, Escape, FieldQuery, QueryStats, load_field
from cssdf.net import CSSDFNet, NetConfig
from tests.field.helpers import near_spheres


@pytest.fixture()
def field():
    return load_field("planar2")


def test_results_are_typed_tuples(field):
    q, pts = np.array([[0.3, -0.4], [1.0, 0.2]]), np.array([[0.5, 0.5], [1.5, -0.2]])
    d, g, i = field.query(q, pts)  # a controller unpacks
    res, stats = field.query_with_stats(q, pts)
    assert isinstance(res, FieldQuery) and isinstance(stats, QueryStats)
    assert np.array_equal(d, res.distance) and np.array_equal(g, res.gradient) and np.array_equal(i, res.index)
    assert stats.evaluated >= len(q) and stats.set_aside == 0
    assert field.query(q, grad=False).gradient is None and (field.query(q).index == SELF).all()


@pytest.mark.parametrize("engine", ["compiled", "torch"])
def test_model_changes_take_effect(field, engine):
    field.engine = engine
    q, pts = torch.tensor([[0.3, -0.4], [1.0, 0.2]]), torch.tensor([[0.5, 0.5], [1.5, -0.2], [0.1, 0.9]])
    before = field.pointwise(q, pts), field.query(q, pts).distance
    with torch.no_grad():  # in place, as an optimiser step would
        field.model.head.bias += 0.125
    after = field.pointwise(q, pts), field.query(q, pts).distance
    assert not torch.equal(before[0], after[0]) and not torch.equal(before[1], after[1])
    fresh = load_field("planar2")
    fresh.engine = engine
    field.model = fresh.model  # a new model: the engines are rebuilt
    assert torch.equal(field.pointwise(q, pts), before[0]) and torch.equal(field.query(q, pts).distance, before[1])


def test_settings_are_checked(field, panda):
    with pytest.raises(InvalidInputError, match="margin must be a finite number >= 0"):
        field.margin = -0.1
    with pytest.raises(InvalidInputError, match="margin must be a finite number >= 0"):
        field.margin = float("nan")
    with pytest.raises(InvalidInputError, match="blend must be a Blend instance, got tuple"):
        field.blend = (0.1, 0.2)
    with pytest.raises(InvalidInputError, match="escape must be a Escape instance, got int"):
        field.escape = 3
    with pytest.raises(InvalidInputError, match="model must be a CSSDFNet instance, got str"):
        field.model = "net.json"
    panda_net = CSSDFNet(NetConfig.for_robot(panda, width=8, depth=1))
    with pytest.raises(InvalidInputError, match="model has dof 7, dim 3; robot 'planar2' has dof 2, dim 2"):
        field.model = panda_net
    for name in ("robot", "cap", "virtual_point"):
        with pytest.raises(AttributeError):
            setattr(field, name, None)
    field.margin = np.float32(0.05)  # numpy numbers are numbers
    field.blend, field.escape = Blend(), Escape()
    assert field.margin == pytest.approx(0.05)


def test_live_settings_change_answers_not_signs(field):
    """``margin`` widens what is evaluated, never the answer; ``blend`` changes values near the robot."""
    gen = torch.Generator().manual_seed(0)
    q = field.robot.sample_configurations(30, gen)
    pts = torch.rand(400, 2, generator=gen) * 4 - 2
    base, base_stats = field.query_with_stats(q, pts)
    field.margin = 0.5
    wide, wide_stats = field.query_with_stats(q, pts)
    assert torch.equal(base.distance, wide.distance) and wide_stats.evaluated > base_stats.evaluated
    field.margin = 0.0
    # planar2 ships without the blend (and the cloud above lies inside the arm's reach, decided at -cap):
    # switch one on, with one point per configuration 2 cm inside to 30 cm outside a moving sphere
    assert not field.blend.on
    near = near_spheres(field.robot, q, gen, -0.02, 0.3)[:, None, :]
    off = field.query(q, near)
    field.blend = Blend(0.4, 0.8, 0.2, 0.4)
    on = field.query(q, near)
    assert torch.equal(torch.sign(on.distance), torch.sign(off.distance))
    changed = (on.distance != off.distance).nonzero()[:, 0].tolist()
    assert changed == [0, 2, 4, 5, 6, 8, 9, 16, 22, 24, 26, 29]  # 12 of 30 (by 1e-4 to 0.045), elsewhere bit for bit
    assert bool((off.distance[changed] > 0).all())  # free answers (0.011 to 0.17) near a sphere


def test_demo_starts_are_free_by_the_field_on_both_engines(demo_problems):
    """``fixed_links`` (default False): the robot's mount, the links no joint moves, is not checked against
    obstacles (MoveIt's allowed-collision convention); the stand's points are set aside, on both engines."""
    comp, ref = load_field("panda"), load_field("panda")
    comp.engine, ref.engine = "compiled", "torch"
    starts = np.stack([pr.start for pr in demo_problems])
    for pr in demo_problems:
        cloud = pr.scene.point_cloud(0.02)
        res, stats = comp.query_with_stats(pr.start, cloud)
        assert float(res.distance) > 0.3, (pr.name, float(res.distance))
        assert stats.set_aside > 0  # the stand's points inside the base link's spheres
        # the same cloud from every start, torch vs compiled: the mount rule is the same in both
        (a, sa), (b, sb) = comp.query_with_stats(starts, cloud), ref.query_with_stats(starts, cloud)
        assert np.abs(a.distance - b.distance).max() <= 1e-5 and np.array_equal(a.index, b.index)
        assert np.allclose(a.gradient, b.gradient, atol=1e-4) and sa.set_aside == sb.set_aside > 0
    for f in (comp, ref):
        f.fixed_links = True  # the strict convention: such points collide in every configuration
        res, stats = f.query_with_stats(demo_problems[0].start, demo_problems[0].scene.point_cloud(0.02))
        assert float(res.distance) == pytest.approx(-f.cap) and stats.set_aside == 0


def test_fixed_links_leave_other_clouds_unchanged():
    from cssdf import Scene

    field = load_field("panda")
    cloud = Scene.benchmark("bookshelf_small").point_cloud(0.03)
    q = field.robot.sample_configurations(40, torch.Generator().manual_seed(3))
    a, stats = field.query_with_stats(q, cloud)
    field.fixed_links = True
    b = field.query(q, cloud)
    assert stats.set_aside == 0 and torch.equal(a.distance, b.distance) and torch.equal(a.gradient, b.gradient)
    with pytest.raises(InvalidInputError):
        field.fixed_links = "no"
