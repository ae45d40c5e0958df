"""scenes/shadow.py: the returns first, then their layers along the camera rays; bad input refused."""

import numpy as np
import pytest

from cssdf.errors import InvalidInputError, NonFiniteInputError, ShapeError
from cssdf.scenes import Box, Pose, fill_shadow


def test_layers_lie_behind_each_return_on_its_ray():
    camera = np.array([-0.6, 0.0, 1.3])
    p = np.array([[0.4, 0.1, 0.5], [0.5, -0.2, 0.9], [0.3, 0.0, 1.3]], np.float32)
    out = fill_shadow(p, camera, depth=0.1, step=0.05)
    assert out.dtype == np.float32 and out.shape == (9, 3)
    np.testing.assert_array_equal(out[:3], p)
    for k, layer in enumerate((out[3:6], out[6:9]), start=1):
        ray = p.astype(np.float64) - camera
        dist = np.linalg.norm(ray, axis=1)
        np.testing.assert_allclose(np.linalg.norm(layer - camera, axis=1), dist + 0.05 * k, atol=1e-6)
        cos = np.einsum("nd,nd->n", layer - camera, ray) / (np.linalg.norm(layer - camera, axis=1) * dist)
        np.testing.assert_allclose(cos, 1.0, atol=1e-6)  # on the ray, behind the return


def test_thinned_layers_keep_one_layer_point_per_voxel():
    camera = np.array([-0.6, 0.0, 1.3])
    returns = Box(np.array([0.1, 0.1, 0.3]), Pose(position=np.array([0.5, 0.2, 0.8]))).surface_points(0.01)
    full = fill_shadow(returns, camera, 0.1, 0.05)
    thin = fill_shadow(returns, camera, 0.1, 0.05, spacing=0.02)
    np.testing.assert_array_equal(thin[: len(returns)], returns)  # every return kept
    layers, kept = full[len(returns):], thin[len(returns):]
    assert len(kept) < len(layers) / 2
    assert {tuple(r) for r in kept.tolist()} <= {tuple(r) for r in layers.tolist()}
    cells = np.floor(kept / 0.02).astype(int)
    assert len(np.unique(cells, axis=0)) == len(kept) == len(np.unique(np.floor(layers / 0.02).astype(int), axis=0))


def test_the_hidden_faces_of_a_box_lie_near_the_filled_shadow():
    # a 10 cm box seen from a camera: its near faces' returns filled 20 cm deep (its longest chord is 17 cm)
    # at 2.5 cm leave every point of its hidden faces within the along-ray half step plus the returns' own
    # spacing of a filled point
    camera = np.array([-0.6, 0.0, 1.3])
    box = Box(np.array([0.1, 0.1, 0.1]), Pose(position=np.array([0.5, 0.2, 0.8])))
    surface = box.surface_points(0.01)
    local = box.pose.to_local(surface)
    normal = np.where(np.abs(np.abs(local) - 0.05) < 1e-6, np.sign(local), 0.0)
    facing = np.einsum("nd,nd->n", normal, camera - surface) > 0
    seen, hidden = surface[facing], surface[~facing]
    filled = fill_shadow(seen, camera, depth=0.2, step=0.025)
    gap = np.min(np.linalg.norm(hidden[:, None] - filled[None], axis=2), axis=1)
    assert gap.max() < 0.0125 + 0.01
    unfilled = np.min(np.linalg.norm(hidden[:, None] - seen[None], axis=2), axis=1)
    assert unfilled.max() > 0.05  # without the fill the far faces are far from every return


def test_empty_zero_depth_and_bad_input():
    camera = np.zeros(3)
    p = np.array([[1.0, 0.0, 0.0]])
    assert fill_shadow(np.zeros((0, 3)), camera, 0.1, 0.05).shape == (0, 3)
    np.testing.assert_array_equal(fill_shadow(p, camera, 0.0, 0.05), p)
    with pytest.raises(InvalidInputError, match="shadow step must be a finite number > 0"):
        fill_shadow(p, camera, 0.1, 0.0)
    for bad in (-0.1, float("nan"), True):
        with pytest.raises(InvalidInputError, match="shadow depth must be a finite number >= 0"):
            fill_shadow(p, camera, bad, 0.05)
    with pytest.raises(ShapeError, match=r"points must be \(N, 3\)"):
        fill_shadow(np.zeros((4, 2)), camera, 0.1, 0.05)
    with pytest.raises(ShapeError, match=r"camera must be a \(3,\) position"):
        fill_shadow(p, np.zeros(2), 0.1, 0.05)
    with pytest.raises(NonFiniteInputError, match="camera must be finite"):
        fill_shadow(p, np.array([0.0, np.inf, 0.0]), 0.1, 0.05)
    assert fill_shadow(np.array([[1, 0, 0]]), camera, 0.1, 0.05).tolist() == [[1.0, 0, 0], [1.05, 0, 0], [1.1, 0, 0]]
    with pytest.raises(NonFiniteInputError, match="points must be finite"):
        fill_shadow(np.array([[np.nan, 0.0, 0.0]]), camera, 0.1, 0.05)
    with pytest.raises(InvalidInputError, match="at the camera's position"):
        fill_shadow(np.zeros((1, 3)), camera, 0.1, 0.05)
