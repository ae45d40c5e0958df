"""field/distance_field.py: typed results, live settings, and a model that changes takes effect."""

import numpy as np
import pytest
import torch

from cssdf.errors import InvalidInputError
from cssdf.field import SELF, Blend, Escape, FieldQuery, QueryStats, load_field
from cssdf.net import CSSDFNet, NetConfig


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
    field.margin, shipped = 0.0, field.blend
    field.blend = Blend()
    off = field.query(q, pts)
    assert torch.equal(torch.sign(off.distance), torch.sign(base.distance))
    assert not torch.equal(off.distance, base.distance) or not shipped.on
