"""planning/obstacles.py: the last cloud's proximity structure, kept per cell, and the planners' cell."""

import numpy as np

from cssdf.geometry.proximity import CELL
from cssdf.planning.obstacles import cloud_proximity, forget_cloud, planning_cell
from cssdf.robots.registry import load_robot


def test_the_planners_cell_follows_the_spheres():
    assert planning_cell(load_robot("panda")) == CELL
    assert planning_cell(load_robot("planar2")) == 0.5 * float(np.median(load_robot("planar2").sphere_radius.numpy()))


def test_the_structure_is_kept_per_cloud_and_cell_and_answers_alike():
    forget_cloud()
    pts = np.random.default_rng(0).uniform(-2.0, 2.0, (400, 2))
    a = cloud_proximity(pts, 2, 0.1)
    assert cloud_proximity(pts, 2, 0.1) is a  # the same cloud at the same cell: kept
    b = cloud_proximity(pts, 2, CELL)
    assert b is not a and b.grid.cell == CELL and a.grid.cell == 0.1
    moved = pts.copy()
    moved[0, 0] += 1e-9
    assert cloud_proximity(moved, 2, CELL) is not b  # any byte changed: a new structure
    centres = np.concatenate([np.random.default_rng(1).uniform(-2.5, 2.5, (300, 2)), np.zeros((300, 1))], axis=1)
    radius = np.full(300, 0.2)
    need = 0.3
    ca, cb = a.clearances(centres, radius, need), b.clearances(centres, radius, need)
    true = np.linalg.norm(centres[:, None, :2] - pts[None], axis=-1).min(axis=1) - radius
    below = true < need
    assert np.allclose(ca[below], true[below]) and np.allclose(cb[below], true[below])  # exact at either cell
    assert (ca[~below] >= need - 1e-12).all() and (cb[~below] >= need - 1e-12).all()
    forget_cloud()
