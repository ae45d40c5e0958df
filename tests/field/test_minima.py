"""DistanceField.minima: a cloud's separated minima. The compiled kernel (every network row once) and its
twin, one masked query per minimum, fed the same input; and what the minima are."""

import numpy as np
import pytest
import torch

from cssdf.errors import InvalidInputError, NonFiniteInputError, ShapeError
from cssdf.field import FAR
from cssdf.field.minima import masked_minima


def _away(field, x, pts, tau):
    """Each configuration's deciding point (the first point where none is within the truncation)."""
    i = np.asarray(field.query(x, pts, max_distance=tau, self_term=False).index)
    return np.where((i >= 0)[:, None], pts[np.maximum(i, 0)], pts[0])


@pytest.mark.parametrize("tau, several", [(0.2, 6), (0.5, 32)])
def test_the_kernel_answers_as_the_masked_queries_bit_for_bit(bookshelf_panda, tau, several):
    comp, _, q, cloud = bookshelf_panda
    pts, x = cloud.numpy(), q[:40].numpy()
    away = _away(comp, x, pts, tau)
    m = comp.minima(x, pts, away, 0.05, 4, tau)
    dist, idx, grad = masked_minima(comp, torch.from_numpy(x), pts[None], away, 0.05**2, 4, tau, True, comp._sentinel())
    assert (m.index[:, 1] >= 0).sum() == several  # of the 40 configurations: several minima within the truncation
    assert np.array_equal(m.distance, dist) and np.array_equal(m.index, idx) and np.array_equal(m.gradient, grad)


def test_the_torch_engine_agrees(bookshelf_panda):
    comp, ref, q, cloud = bookshelf_panda
    pts, x = cloud.numpy(), q[:16].numpy()
    away = _away(comp, x, pts, 0.3)
    a = comp.minima(x, pts, away, 0.05, 3, 0.3)
    b = ref.minima(x, pts, away, 0.05, 3, 0.3)  # the masked queries on the torch engine
    same = a.index == b.index
    # float32 round-off may decide a near-tie differently on the two engines: 5 % allowed (measured: none)
    # of 16 x 3 minima, 15 within the truncation (the certified lower bound clamps the rest above it)
    assert same.mean() >= 0.95 and (a.index >= 0).sum() == 15
    assert np.allclose(a.distance[same], b.distance[same], atol=1e-5)
    assert np.allclose(a.gradient[same], b.gradient[same], atol=1e-4)


def test_each_minimum_is_the_cloud_without_the_balls_taken(bookshelf_panda):
    comp, _, q, cloud = bookshelf_panda
    pts, x = cloud.numpy(), q[:40].numpy()
    tau, sep = 0.4, 0.08
    away = _away(comp, x, pts, tau)
    m = comp.minima(x, pts, away, sep, 3, tau, grad=False)
    assert m.gradient is None and m.distance.dtype == np.float32
    checked = 0
    for b in np.flatnonzero(m.index[:, 0] >= 0)[:6]:
        taken = [away[b]]
        for j in range(3):
            keep = np.all([np.linalg.norm(pts.astype(np.float64) - t, axis=1) >= sep for t in taken], axis=0)
            r = comp.query(x[b], pts[keep], max_distance=tau, self_term=False)
            if int(r.index) == FAR:
                assert (m.index[b, j:] == FAR).all() and (m.distance[b, j:] == np.float32(tau)).all()
                break
            assert m.index[b, j] == np.flatnonzero(keep)[int(r.index)] and m.distance[b, j] == float(r.distance)
            assert j == 0 or m.distance[b, j] >= m.distance[b, j - 1]  # a minimum over fewer points
            taken.append(pts[m.index[b, j]])
            checked += 1
    assert checked == 18  # 6 configurations x 3 minima, each within the truncation


def test_small_clouds_edge_cases_and_bad_input(bookshelf_panda):
    comp, _, q, cloud = bookshelf_panda
    x = q[:5].numpy()
    few = cloud.numpy()[::40]  # below the reach filter's size: the whole cloud is the selection
    away = few[:5]
    m = comp.minima(x, few, away, 0.05, 2, 0.3)
    ref = masked_minima(comp, torch.from_numpy(x), few[None], away, 0.05**2, 2, 0.3, True, comp._sentinel())
    assert np.array_equal(m.index, ref[1]) and np.array_equal(m.distance, ref[0])
    none = comp.minima(x, few, away, 0.05, 0, 0.3)
    assert none.distance.shape == (5, 0) and none.gradient.shape == (5, 0, 7)
    empty = comp.minima(x, np.zeros((0, 3), np.float32), away, 0.05, 2, 0.3)
    assert (empty.index == FAR).all() and (empty.distance == np.float32(0.3)).all() and not empty.gradient.any()
    for kw, err, msg in [
        (dict(count=-1), InvalidInputError, "count"),
        (dict(separation=0.0), InvalidInputError, "separation"),
        (dict(max_distance=None), InvalidInputError, "finite max_distance"),
        (dict(away=away[:3]), ShapeError, "away"),
        (dict(points=np.stack([few] * 5)), ShapeError, "one cloud"),
    ]:
        args = dict(q=x, points=few, away=away, separation=0.05, count=2, max_distance=0.3) | kw
        with pytest.raises(err, match=msg):
            comp.minima(**args)
    with pytest.raises(InvalidInputError, match="max_distance"):
        comp.minima(x, few, away, 0.05, 2, float("inf"))
    with pytest.raises(NonFiniteInputError, match="away"):
        comp.minima(x, few, np.where(np.arange(3) == 1, np.nan, away), 0.05, 2, 0.3)
