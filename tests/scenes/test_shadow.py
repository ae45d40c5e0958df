"""scenes/shadow.py: the returns first, then the hidden grid within depth of them; bad input refused."""

import numpy as np
import pytest

from cssdf.errors import InvalidInputError, NonFiniteInputError, ShapeError
from cssdf.scenes import Box, Pose, fill_shadow


CAMERA = np.array([-0.6, 0.0, 1.3])


def _faces(box, camera):
    """A box's surface at 1 cm split into what the camera sees and what it does not."""
    surface = box.surface_points(0.01)
    local = box.pose.to_local(surface)
    normal = np.where(np.abs(np.abs(local) - np.asarray(box.size) / 2) < 1e-6, np.sign(local), 0.0)
    facing = np.einsum("nd,nd->n", normal, camera - surface) > 0
    return surface[facing], surface[~facing]


def _hidden_by(points, returns, camera, step):
    """Brute force: a return nearer the camera within ``step`` of each point's ray, at the return's range."""
    v, w = points - camera, returns - camera
    r, R = np.linalg.norm(v, axis=1), np.linalg.norm(w, axis=1)
    cos = np.clip((v @ w.T) / (r[:, None] * R[None]), -1, 1)
    return np.any((np.arccos(cos) <= np.arctan(step / R)[None] + 1e-9) & (R[None] < r[:, None]), axis=1)


def test_fill_is_the_hidden_grid_within_depth_of_a_return():
    box = Box(np.array([0.1, 0.1, 0.3]), Pose(position=np.array([0.4, 0.2, 0.6])))
    seen, _ = _faces(box, CAMERA)
    assert fill_shadow(seen.astype(np.float32), CAMERA, depth=0.1, step=0.02).dtype == np.float32
    out = fill_shadow(seen, CAMERA, depth=0.1, step=0.02)
    np.testing.assert_array_equal(out[: len(seen)], seen)
    fill = out[len(seen) :]
    # every filled point is a grid centre, within depth of a return, hidden by one
    np.testing.assert_allclose(fill / 0.02 - 0.5, np.round(fill / 0.02 - 0.5), atol=1e-4)
    assert np.min(np.linalg.norm(fill[:, None] - seen[None], axis=2), axis=1).max() <= 0.1 + 1e-6
    assert _hidden_by(fill, seen, CAMERA, 0.02).all()
    # and every grid centre that is both is filled (the brute force over the returns' box grown by depth)
    lo, hi = np.floor((seen.min(0) - 0.1) / 0.02), np.floor((seen.max(0) + 0.1) / 0.02)
    axes = [0.02 * (np.arange(lo[a], hi[a] + 1) + 0.5) for a in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    near = np.min(np.linalg.norm(grid[:, None] - seen[None], axis=2), axis=1) <= 0.1
    want = grid[near][_hidden_by(grid[near], seen, CAMERA, 0.02)]
    assert len(want) == len(fill)
    np.testing.assert_allclose(want[np.lexsort(want.T)], fill[np.lexsort(fill.T)], atol=1e-9)


def test_seen_space_is_never_filled():
    # in front of the near face, and beside the box where the camera sees past it
    box = Box(np.array([0.1, 0.1, 0.3]), Pose(position=np.array([0.4, 0.2, 0.6])))
    seen, _ = _faces(box, CAMERA)
    fill = fill_shadow(seen, CAMERA, depth=0.1, step=0.02)[len(seen) :]
    toward = np.linalg.norm(fill - CAMERA, axis=1)
    assert toward.min() > np.linalg.norm(seen - CAMERA, axis=1).min()
    local = box.pose.to_local(fill)
    beside = np.abs(local[:, 1]) > 0.05 + 0.02 + 0.02  # past the silhouette by more than a cube and a disc
    assert not np.any(beside & (local[:, 0] < 0.0))  # nothing beside the box on the camera's side


def test_the_hidden_faces_of_a_box_seen_steeply_lie_near_the_fill():
    # the Panda's run 20 (H = 100): a 10 x 10 x 30 cm box just in front of a camera above it, seen at ~80
    # degrees to its near face. Filled within its smaller side, every point of its hidden faces lies within a
    # cube's half diagonal of a filled point; along the rays to the same depth (the fill before) 7.6 cm off
    box = Box(np.array([0.1, 0.1, 0.3]), Pose(position=np.array([-0.388, -0.048, 0.424])))
    seen, hidden = _faces(box, CAMERA)
    filled = fill_shadow(seen, CAMERA, depth=0.1, step=0.02)
    gap = np.min(np.linalg.norm(hidden[:, None] - filled[None], axis=2), axis=1)
    assert gap.max() < 0.02 * np.sqrt(3) / 2
    ray = (seen - CAMERA) / np.linalg.norm(seen - CAMERA, axis=1, keepdims=True)
    along = np.concatenate([seen, seen + 0.05 * ray, seen + 0.1 * ray])
    assert np.min(np.linalg.norm(hidden[:, None] - along[None], axis=2), axis=1).max() > 0.05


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
    one = fill_shadow(np.array([[1, 0, 0]]), camera, 0.1, 0.05)  # integer returns: floats; behind it on its ray
    assert one.dtype == np.float64 and one[0].tolist() == [1.0, 0, 0] and len(one) > 1
    assert np.all(one[1:, 0] > 1.0)
    with pytest.raises(NonFiniteInputError, match="points must be finite"):
        fill_shadow(np.array([[np.nan, 0.0, 0.0]]), camera, 0.1, 0.05)
    with pytest.raises(InvalidInputError, match="at the camera's position"):
        fill_shadow(np.zeros((1, 3)), camera, 0.1, 0.05)
