"""``query(..., max_distance=tau)``: exact below tau, certified >= tau above it (rules/composite.py), on
both engines; bad values refused; clouds that change size between calls (a depth camera)."""

import numpy as np
import pytest
import torch

from cssdf.errors import InvalidInputError, ShapeError
from cssdf.field import FAR, load_field


@pytest.mark.parametrize("tau", [0.05, 0.2, 0.5])
@pytest.mark.parametrize("engine", ["compiled", "torch"])
def test_exact_below_and_certified_above(bookshelf_panda, engine, tau):
    comp, ref, q, cloud = bookshelf_panda
    field = comp if engine == "compiled" else ref
    (full, full_stats), (cut, cut_stats) = (
        field.query_with_stats(q, cloud),
        field.query_with_stats(q, cloud, max_distance=tau),
    )
    below = full.distance < tau
    assert below.any() and (~below).any()
    far = cut.index == FAR
    assert torch.equal(far, ~below)  # certified >= tau exactly where the exact answer is
    assert (cut.distance[far] == np.float32(tau)).all() and (cut.gradient[far] == 0).all()
    if engine == "compiled":  # row values do not depend on which rows run: bit for bit
        assert torch.equal(cut.distance[below], full.distance[below]) and torch.equal(
            cut.index[below], full.index[below]
        )
        assert torch.equal(cut.gradient[below], full.gradient[below])
    else:  # equal up to float32 round-off of batched products
        assert (cut.distance[below] - full.distance[below]).abs().max() <= 1e-6
        assert torch.allclose(cut.gradient[below], full.gradient[below], atol=1e-5)
    assert cut_stats.evaluated < full_stats.evaluated  # the truncation skips points


def test_single_configuration_and_no_points(bookshelf_panda):
    comp, _, q, cloud = bookshelf_panda
    far = comp.query(q[0], cloud, max_distance=1e-3)
    assert far.index == FAR and float(far.distance) == np.float32(1e-3) and not far.gradient.any()
    self_only = comp.query(q[:5], max_distance=10.0)  # the self term alone, below a large tau: exact
    assert torch.equal(self_only.distance, comp.query(q[:5]).distance)


@pytest.mark.parametrize("bad", [0, -0.1, float("nan"), "0.2", True, [0.1]])
def test_bad_max_distance(bookshelf_panda, bad):
    comp, _, q, cloud = bookshelf_panda
    with pytest.raises(InvalidInputError, match=r"^max_distance must be a number > 0 \(rad\) or None, got "):
        comp.query(q[0], cloud, max_distance=bad)


def test_clouds_that_change_size(bookshelf_panda):
    """A cloud of another size at every call (a depth camera) gives what a fresh field gives."""
    comp, _, q, cloud = bookshelf_panda
    gen = torch.Generator().manual_seed(8)
    for n in (100, 5000, 37, 5000, 1):
        pts = cloud[torch.randperm(len(cloud), generator=gen)[:n]]
        a, b = comp.query(q[:8], pts, max_distance=0.3), load_field("panda").query(q[:8], pts, max_distance=0.3)
        assert torch.equal(a.distance, b.distance) and torch.equal(a.index, b.index)


def test_horizons_of_mixed_members_are_refused_clearly(bookshelf_panda):
    comp, _, q, cloud = bookshelf_panda
    msg = r"^q mixes arrays of different kinds, dtypes or devices \(.*\): give one array"
    with pytest.raises(InvalidInputError, match=msg):
        comp.query([q[0], q[1].double()], cloud)  # a horizon of states in two dtypes
    with pytest.raises(InvalidInputError, match=msg):
        comp.query([q[0], q[1].numpy()], cloud)  # a tensor and an array
    with pytest.raises(InvalidInputError, match=r"^points mixes arrays"):
        comp.query(q[:2], [cloud[:3].numpy(), cloud[:3].double().numpy()])
    with pytest.raises(ShapeError, match=r"^points members have different shapes"):
        comp.query(q[:2], [cloud[:3], cloud[:4]])  # ragged point sets
    same = comp.query([q[0], q[1]], cloud)  # members that agree: one batch
    assert torch.equal(same.distance, comp.query(q[:2], cloud).distance)
