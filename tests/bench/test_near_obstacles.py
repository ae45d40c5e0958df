"""Exactness where planners and controllers live: free configurations whose deciding point is an obstacle
point, near the bookshelf, one per query and as a horizon. Culled == unculled, bit for bit (compiled)."""

import torch

from cssdf import Scene
from cssdf.bench.near_obstacles import _motions
from cssdf.experiments.obstacle_decided import obstacle_decided, subsample
from cssdf.field import load_field


def test_culled_equals_unculled_near_obstacles():
    field = load_field("panda")
    field.engine = "compiled"  # unculled queries of many pairs would otherwise run on torch
    cloud = torch.as_tensor(Scene.benchmark("bookshelf_small").point_cloud(0.01))
    bins = obstacle_decided(field, cloud, seed=3, draws=1500)
    configs = torch.cat(
        [v for (lo, _), v in bins.items() if lo < 0.6]
    )  # beyond, every point is within the bound's reach
    assert len(configs) >= 12 and all(len(v) for (lo, _), v in bins.items() if lo < 0.6)
    pts = subsample(cloud, 4000, 2)
    for q in configs:
        (a, sa), (b, sb) = field.query_with_stats(q, pts), field.query_with_stats(q, pts, cull=False)
        assert (
            torch.equal(a.distance, b.distance)
            and torch.equal(a.index, b.index)
            and torch.equal(a.gradient, b.gradient)
        )
        assert int(a.index) >= 0 and sa.evaluated < sb.evaluated
    for qs in _motions(field, cloud, configs[:6], 10, 0.01, count=2):  # horizons in one call
        a, b = field.query(qs, pts), field.query(qs, pts, cull=False)
        assert (
            torch.equal(a.distance, b.distance)
            and torch.equal(a.index, b.index)
            and torch.equal(a.gradient, b.gradient)
        )
