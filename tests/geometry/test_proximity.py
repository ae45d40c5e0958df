"""The per-cloud proximity structure: exact below ``need`` and a lower bound above it, against brute force
on random clouds and spheres; bad clouds; bounded memory; a changed cloud is told apart."""

import numpy as np
import pytest

from cssdf.errors import InputWarning, NonFiniteInputError, ShapeError
from cssdf.geometry.proximity import FAR, MAX_CELLS, CloudProximity


def _brute(points, centres, radius):
    d = np.sqrt(((centres[:, None, :] - points[None]) ** 2).sum(-1)).min(1)
    return d - radius


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("kind", ["volume", "surface"])
def test_clearance_is_exact_below_need_and_a_bound_above(seed, kind):
    rng = np.random.default_rng(seed)
    if kind == "volume":
        pts = rng.uniform([-1, -1, 0], [1, 1, 1.2], (3000, 3))
    else:  # a shelf-like surface cloud: two planes
        u = rng.uniform(-0.8, 0.8, (3000, 2))
        pts = np.c_[u[:, 0], u[:, 1] * 0.5, np.where(rng.random(3000) < 0.5, 0.3, 0.9)]
    prox = CloudProximity(pts.astype(np.float32))
    centres = rng.uniform(-1.5, 1.5, (4000, 3))  # inside and outside the cloud's box
    radius = rng.uniform(0.01, 0.1, 4000)
    truth = _brute(prox.points, centres, radius)
    for need in (0.0, 0.01, 0.05, 0.2):
        got = prox.clearances(centres, radius, need)
        assert np.all(got <= truth + 1e-12)  # never more than the truth: no point is missed
        below = truth < need
        assert below.any()
        assert np.allclose(got[below], truth[below], atol=1e-12)  # exact where it decides
        assert np.all(got[~below] >= need - 1e-12)  # and shows >= need where the truth is


def test_near_selects_exactly_the_points_within_the_radius():
    rng = np.random.default_rng(4)
    pts = rng.uniform(-1, 1, (2000, 3))
    prox = CloudProximity(pts)
    centres, radius = rng.uniform(-1, 1, (20, 3)), rng.uniform(0.05, 0.3, 20)
    d = np.sqrt(((pts[None] - centres[:, None]) ** 2).sum(-1))
    want = np.flatnonzero((d <= radius[:, None]).any(0))
    assert np.array_equal(prox.near(centres, radius), want)


def test_bad_clouds():
    pts = np.random.default_rng(0).uniform(-1, 1, (50, 3))
    bad = np.concatenate([pts, [[np.nan, 0, 0], [0, np.inf, 0]]])
    with pytest.warns(InputWarning, match="2 of 52 rows hold NaN or inf and were dropped"):
        prox = CloudProximity(bad)
    assert len(prox) == 50
    with pytest.raises(NonFiniteInputError, match="float32"):
        CloudProximity(np.array([[1e300, 0.0, 0.0]]))
    with pytest.raises(ShapeError):
        CloudProximity(np.zeros((4, 5)))
    empty = CloudProximity(np.zeros((0, 3)))
    assert len(empty) == 0 and empty.clearances(np.zeros((2, 3)), 0.1, 0.05)[0] == FAR
    flat = CloudProximity(np.array([[1.0, 2.0]]))  # 2-D points: z = 0
    assert np.isclose(flat.clearances(np.array([[1.0, 2.0, 0.5]]), 0.0, 1.0)[0], 0.5)


def test_a_huge_extent_keeps_the_cell_count_bounded():
    pts = np.array([[0.0, 0.0, 0.0], [100.0, 100.0, 100.0], [0.01, 0.0, 0.0]])
    prox = CloudProximity(pts)
    assert np.prod(prox.grid.dims) <= MAX_CELLS * 1.1
    got = prox.clearances(np.array([[0.5, 0.0, 0.0], [50.0, 50.0, 50.0]]), 0.0, 1.0)
    truth = _brute(prox.points, np.array([[0.5, 0.0, 0.0], [50.0, 50.0, 50.0]]), 0.0)
    assert np.isclose(got[0], truth[0]) and got[1] <= truth[1]


def test_matches_tells_an_edited_cloud_apart():
    pts = np.random.default_rng(1).uniform(-1, 1, (500, 3)).astype(np.float32)
    prox = CloudProximity(pts)
    assert prox.matches(pts) and prox.matches(pts.copy())
    edited = pts.copy()
    edited[250, 1] += 1e-3
    assert not prox.matches(edited) and not prox.matches(pts[:-1]) and not prox.matches(pts.astype(np.float64))
