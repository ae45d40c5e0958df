"""What the viewer reads off the field: eq. 4, the per-point colours asked only where the reach filter
keeps a point, never a point within the colour range left out."""

import numpy as np
import pytest

import cssdf
from cssdf.viewer.readout import DISTANCE_RANGE, distance_colors, field_readout


@pytest.fixture(scope="module")
def field():
    return cssdf.load_field("planar2")


def test_readout_matches_the_field_and_misses_no_point_in_range(field):
    rng = np.random.default_rng(0)
    cloud = rng.uniform(-6.0, 6.0, (400, 2)).astype(np.float32)
    for q in (np.array([0.3, 0.8]), np.array([-2.0, 1.5])):
        r = field_readout(field, q, cloud)
        full = field.query(q, cloud)
        assert r.distance == pytest.approx(float(full.distance))
        np.testing.assert_allclose(r.gradient, full.gradient)
        assert r.self_term == pytest.approx(float(field.query(q).distance))
        every = np.asarray(field.pointwise(q, cloud)).reshape(-1)
        inside = every <= DISTANCE_RANGE
        assert np.all(np.isfinite(r.point_distance[inside])), "a point within the colour range was not asked"
        asked = np.isfinite(r.point_distance)
        np.testing.assert_allclose(r.point_distance[asked], every[asked], atol=1e-5)
        assert r.asked == int(asked.sum()) < len(cloud)
        margins = np.minimum(q + np.pi, np.pi - q)
        assert r.limit_margin == pytest.approx(margins.min()) and r.limit_joint == f"joint{int(np.argmin(margins)) + 1}"


def test_readout_without_a_cloud_is_the_self_term(field):
    r = field_readout(field, np.array([0.1, 2.9]), np.zeros((0, 2), np.float32))
    assert r.index == -1 and r.distance == pytest.approx(r.self_term) and r.asked == 0


def test_colours():
    c = distance_colors(np.array([-0.1, 0.0, 0.25, DISTANCE_RANGE, np.inf, 2.0]))
    assert c.dtype == np.uint8 and c.shape == (6, 3)
    assert tuple(c[0]) == (110, 0, 40)  # in collision
    assert c[1, 0] > c[1, 1] and c[3, 1] > c[3, 0]  # red at 0, green at the range's end
    assert tuple(c[4]) == tuple(c[5]) == (170, 175, 180)  # beyond
