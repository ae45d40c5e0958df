"""DistanceField.candidates: the points a truncated query can need, per configuration, padded with a
sentinel; a query over them answers as over the whole cloud, and masking with the sentinel is a query
of the cloud without those points."""

import numpy as np
import pytest

from cssdf.errors import InvalidInputError, ShapeError
from cssdf.field import FAR


@pytest.mark.parametrize("self_term", [True, False])
def test_a_query_over_the_candidates_answers_as_over_the_cloud(bookshelf_panda, self_term):
    comp, _, q, cloud = bookshelf_panda
    pts, x = cloud.numpy(), q[:24].numpy()
    tau = 0.2
    cand = comp.candidates(x, pts, tau)
    assert cand.points.shape[:2] == cand.index.shape and cand.points.shape[0] == len(x)
    assert cand.points.shape[1] < len(pts)  # the filter applies: most of the shelf is out of reach
    pad = cand.index < 0
    assert pad.any(axis=1).all() and np.array_equal(
        cand.points[pad], np.broadcast_to(cand.sentinel, (int(pad.sum()), 3))
    )
    full = comp.query(x, pts, max_distance=tau, self_term=self_term)
    sub = comp.query(x, cand.points, max_distance=tau, self_term=self_term)
    assert np.array_equal(np.asarray(full.distance), np.asarray(sub.distance))
    assert np.allclose(np.asarray(full.gradient), np.asarray(sub.gradient), atol=1e-6)
    i = np.asarray(sub.index)
    mapped = np.where(i >= 0, cand.index[np.arange(len(x)), np.maximum(i, 0)], i)
    assert np.array_equal(mapped, np.asarray(full.index))


def test_masking_with_the_sentinel_removes_points(bookshelf_panda):
    comp, _, q, cloud = bookshelf_panda
    pts, x = cloud.numpy(), q[:24].numpy()
    tau = 0.2
    cand = comp.candidates(x, pts, tau)
    first = np.asarray(comp.query(x, pts, max_distance=tau, self_term=False).index)
    b = int(np.flatnonzero(first >= 0)[0])  # a configuration with a point within the truncation
    hide = np.linalg.norm(cand.points[b] - pts[first[b]], axis=1) < 0.05
    masked = np.where(hide[:, None], cand.sentinel, cand.points[b]).astype(np.float32)
    keep = np.linalg.norm(pts - pts[first[b]], axis=1) >= 0.05
    a = comp.query(x[b], masked, max_distance=tau, self_term=False)
    ref = comp.query(x[b], pts[keep], max_distance=tau, self_term=False)
    assert float(a.distance) == float(ref.distance)
    assert int(a.index) >= 0  # another point within the truncation decides (here candidate 219, at 0.147)
    assert cand.index[b, int(a.index)] == np.flatnonzero(keep)[int(ref.index)]
    only = np.broadcast_to(cand.sentinel, (5, 3)).astype(np.float32)  # nothing but the sentinel: nothing to meet
    assert int(comp.query(x[b], only, max_distance=tau, self_term=False).index) == FAR


def test_candidates_of_a_small_cloud_and_bad_input(bookshelf_panda):
    comp, _, q, cloud = bookshelf_panda
    few = cloud.numpy()[:50]
    cand = comp.candidates(q[:3].numpy(), few, 0.2)
    assert np.array_equal(cand.index, np.tile(np.arange(50), (3, 1))) and np.array_equal(cand.points[1], few)
    with pytest.raises(InvalidInputError, match="finite max_distance"):
        comp.candidates(q[:3].numpy(), few, float("inf"))
    with pytest.raises(ShapeError, match="one cloud"):
        comp.candidates(q[:3].numpy(), np.stack([few] * 3), 0.2)
