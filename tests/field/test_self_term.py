"""``query(..., self_term=False)``: eq. 4 over the points alone, on both engines; where a point decides
the full query it is that query's answer bit for bit, where the self term decides it is no smaller;
culled == unculled, truncated == untruncated below the truncation, reach filter on == off; no point to
meet gives FAR."""

import numpy as np
import pytest
import torch

from cssdf.errors import InvalidInputError
from cssdf.field import FAR, SELF


@pytest.mark.parametrize("engine", ["compiled", "torch"])
def test_obstacles_alone(bookshelf_panda, engine):
    comp, ref, q, cloud = bookshelf_panda
    field = comp if engine == "compiled" else ref
    full, obs = field.query(q, cloud), field.query(q, cloud, self_term=False)
    point = (full.index >= 0) & (full.distance >= 0)
    own = (full.index == SELF) & (full.distance >= 0)
    assert point.sum() >= 10 and own.sum() >= 10  # both cases are met
    assert torch.equal(obs.distance[point], full.distance[point]) and torch.equal(obs.index[point], full.index[point])
    assert torch.equal(obs.gradient[point], full.gradient[point])
    assert (obs.distance[own] > full.distance[own]).all() and (obs.index[own] >= 0).all()
    assert (obs.index != SELF).all()
    unculled = field.query(q[:20], cloud, self_term=False, cull=False)  # every point through the network: 20 of them
    assert torch.equal(unculled.distance, obs.distance[:20]) and torch.equal(unculled.index, obs.index[:20])


def test_engines_agree(bookshelf_panda):
    comp, ref, q, cloud = bookshelf_panda
    a, b = comp.query(q, cloud, self_term=False), ref.query(q, cloud, self_term=False)
    assert torch.equal(a.index, b.index)
    assert (a.distance - b.distance).abs().max() <= 1e-6
    assert torch.allclose(a.gradient, b.gradient, atol=1e-4)


@pytest.mark.parametrize("tau", [0.1, 0.3])
def test_truncated_and_filtered(bookshelf_panda, tau):
    comp, _, q, cloud = bookshelf_panda
    full = comp.query(q, cloud, self_term=False)
    cut = comp.query(q, cloud, self_term=False, max_distance=tau)
    below = full.distance < tau
    assert below.any() and (~below).any()
    assert torch.equal(cut.index == FAR, ~below) and (cut.distance[~below] == np.float32(tau)).all()
    assert torch.equal(cut.distance[below], full.distance[below]) and torch.equal(
        cut.gradient[below], full.gradient[below]
    )
    comp.reach_filter = False
    try:
        off = comp.query(q, cloud, self_term=False, max_distance=tau)
    finally:
        comp.reach_filter = True
    assert torch.equal(off.distance, cut.distance) and torch.equal(off.index, cut.index)


@pytest.mark.parametrize("engine", ["compiled", "torch"])
def test_nothing_to_meet(bookshelf_panda, engine):
    comp, ref, q, _ = bookshelf_panda
    field = comp if engine == "compiled" else ref
    far_away = torch.tensor([[40.0, 0.0, 0.0], [0.0, -40.0, 3.0]])  # outside every reach
    for pts, tau, value in ((None, None, field.cap), (far_away, None, field.cap), (far_away, 0.3, 0.3)):
        r = field.query(q[:4], pts, self_term=False, max_distance=tau)
        assert (r.index == FAR).all() and (r.distance == np.float32(value)).all() and not r.gradient.any()


@pytest.mark.parametrize("bad", [0, "no", None])
def test_bad_self_term(bookshelf_panda, bad):
    comp, _, q, cloud = bookshelf_panda
    with pytest.raises(InvalidInputError, match=r"^self_term must be a bool instance, got "):
        comp.query(q[0], cloud, self_term=bad)
