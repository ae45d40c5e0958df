"""``DistanceGrid``: the scene's signed distance on a grid, interpolated."""

import numpy as np
import pytest

from cssdf.errors import InvalidInputError, NonFiniteInputError, ShapeError
from cssdf.geometry.distance_grid import DistanceGrid, covering_bounds
from cssdf.scenes.primitives import Box, Circle, Cylinder, Pose, Sphere
from cssdf.scenes.scene import Scene, scene_2d

RES = 0.02


def _scene() -> Scene:
    rot = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    return Scene(
        (
            Box(size=np.array([0.2, 0.3, 0.1]), pose=Pose(np.array([0.3, 0.0, 0.2]), rot)),
            Sphere(radius=0.1, pose=Pose(np.array([-0.2, 0.2, 0.3]))),
            Cylinder(radius=0.05, height=0.3, pose=Pose(np.array([0.0, -0.3, 0.1]))),
        )
    )


BOUNDS = np.array([[-0.5, -0.6, -0.2], [0.6, 0.5, 0.6]])


def test_the_scene_grid_interpolates_the_signed_distance_within_a_cell():
    scene = _scene()
    grid = DistanceGrid.from_scene(scene, BOUNDS, RES)
    x = np.random.default_rng(0).uniform(BOUNDS[0], BOUNDS[1], (4000, 3))
    d, g = grid.query(x)
    assert d.shape == (4000,) and g.shape == (4000, 3)
    assert np.abs(d - scene.sdf(x)).max() <= RES  # a 1-Lipschitz field interpolated over cells of side RES
    assert (d < 0).sum() > 0 and ((d < 0) == (scene.sdf(x) < 0)).mean() > 0.97


def test_the_gradient_points_away_from_a_sphere():
    c = np.array([0.1, 0.0, 0.2])
    grid = DistanceGrid.from_scene(Scene((Sphere(radius=0.1, pose=Pose(c)),)), BOUNDS, RES)
    x = c + np.random.default_rng(1).normal(size=(500, 3)) * 0.15
    x = x[np.linalg.norm(x - c, axis=1) > 0.05]
    x = x[((x > BOUNDS[0] + RES) & (x < BOUNDS[1] - RES)).all(axis=1)]
    _, g = grid.query(x)
    radial = (x - c) / np.linalg.norm(x - c, axis=1, keepdims=True)
    cos = (g * radial).sum(1) / np.linalg.norm(g, axis=1)
    assert cos.min() > 0.95


def test_outside_the_box_the_distance_grows_with_the_way_out():
    grid = DistanceGrid.from_scene(_scene(), BOUNDS, RES)
    inside = np.array([[0.6, 0.0, 0.2]])
    out = inside + np.array([[0.3, 0.0, 0.0]])
    (d_in,), _ = grid.query(inside)
    (d_out,), (g_out,) = grid.query(out)
    assert d_out == pytest.approx(d_in + 0.3) and np.allclose(g_out, [1.0, 0.0, 0.0])


def test_a_planar_grid():
    scene = scene_2d([Circle(np.array([1.0, 0.5]), 0.3)])
    grid = DistanceGrid.from_scene(scene, np.array([[0.0, -0.5], [2.0, 1.5]]), 0.01)
    x = np.random.default_rng(3).uniform([0.0, -0.5], [2.0, 1.5], (1000, 2))
    d, g = grid.query(x)
    assert grid.dim == 2 and g.shape == (1000, 2) and np.abs(d - scene.sdf(x)).max() <= 0.01


def test_covering_bounds_keep_within_the_workspace():
    ws = np.array([[-1.0, -1.0, -1.0], [1.0, 1.0, 1.0]])
    b = covering_bounds(np.array([[0.9, 0.0, 0.0], [0.5, -0.2, 0.1]]), ws, 0.3)
    assert np.allclose(b, [[0.2, -0.5, -0.3], [1.0, 0.3, 0.4]])
    assert np.allclose(covering_bounds(np.zeros((0, 3)), ws, 0.3), ws)


def test_bad_grids_are_refused():
    scene = _scene()
    with pytest.raises(InvalidInputError, match="resolution must be a number > 0"):
        DistanceGrid.from_scene(scene, BOUNDS, 0.0)
    with pytest.raises(InvalidInputError, match="resolution must be finite"):
        DistanceGrid.from_scene(scene, BOUNDS, float("inf"))
    with pytest.raises(ShapeError, match=r"bounds must be \(2, 3\)"):
        DistanceGrid.from_scene(scene, BOUNDS[:, :2], RES)
    with pytest.raises(InvalidInputError, match="lower <= upper"):
        DistanceGrid.from_scene(scene, BOUNDS[::-1], RES)
    with pytest.raises(InvalidInputError, match="exceeds 20000000"):
        DistanceGrid.from_scene(scene, np.array([[-10.0] * 3, [10.0] * 3]), 0.01)
    with pytest.raises(NonFiniteInputError, match="NaN or inf"):
        DistanceGrid.from_scene(scene, BOUNDS, 0.05).query(np.array([[0.0, 0.0, np.nan]]))
    with pytest.raises(ShapeError, match=r"points must be \(\.\.\., 3\)"):
        DistanceGrid.from_scene(scene, BOUNDS, 0.05).query(np.zeros((4, 2)))
