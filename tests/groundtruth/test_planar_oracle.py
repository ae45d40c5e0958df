"""The planar oracle against brute force: a 2048^2 C-space grid and exact distance transforms."""

import numpy as np
import pytest

from cssdf.groundtruth import cspace_distance, self_distance
from cssdf.groundtruth.brute_force import grid_axes, point_grid, self_grid, signed_edt

N = 2048


def _compare(robot, d_grid, q_idx, d_oracle, cell):
    axis, _ = grid_axes(robot, N)
    q = axis[q_idx]
    edge = np.minimum(q - (-np.pi), np.pi - q).min(1)  # distance to the grid's edge
    ok = np.abs(d_oracle) < edge - 3 * cell  # the nearest boundary lies inside the grid
    ref = d_grid[q_idx[:, 0], q_idx[:, 1]]
    err = np.abs(d_oracle - ref)[ok]
    return err, ok.sum()


def _query_cells(d_grid, rng, n=150):
    """Half uniform, half near the boundary (|d| < 0.1): where labels matter most."""
    uni = rng.integers(0, N, (n, 2))
    near = np.argwhere(np.abs(d_grid) < 0.1)
    pick = near[rng.choice(len(near), n)] if len(near) else uni
    return np.concatenate([uni, pick])


@pytest.mark.parametrize(
    "p",
    [
        [4.0, 0.5],  # near link 2 at home
        [1.5, -0.1],  # inside link 1's circles for q1 ~ 0
        [5.9, 0.0],  # near the end of reach
        [-2.0, 3.5],
        [0.3, 0.2],  # close to the base: only link 1 and the elbow circles reach it
    ],
)
def test_point_distance_matches_grid(planar, p):
    p = np.array(p)
    rng = np.random.default_rng(0)
    d_grid = signed_edt(point_grid(planar, p, N), grid_axes(planar, N)[1])
    idx = _query_cells(d_grid, rng)
    axis, cell = grid_axes(planar, N)
    d, g, qb = cspace_distance(planar, axis[idx], p[None], include_self=False)
    err, n = _compare(planar, d_grid, idx, d[:, 0], cell)
    assert n > 100
    assert err.mean() <= 0.005, err.mean()
    assert err.max() <= 2 * cell, (err.max(), cell)
    # eq. truth-gen: unit gradients, boundary = q - d grad
    fin = np.abs(d[:, 0]) < 5
    assert np.allclose(np.linalg.norm(g[fin, 0], axis=-1), 1.0, atol=1e-6)
    assert np.allclose(axis[idx][fin] - d[fin, 0, None] * g[fin, 0], qb[fin, 0], atol=1e-6)


def test_self_distance_matches_grid(planar):
    rng = np.random.default_rng(1)
    _, cell = grid_axes(planar, N)
    d_grid = signed_edt(self_grid(planar, N), cell)
    idx = _query_cells(d_grid, rng)
    axis, _ = grid_axes(planar, N)
    d, g = self_distance(planar, axis[idx])
    # joint limits are the grid's edges: inside the limits the grid sees only self-collision
    lim = np.minimum(axis[idx] + np.pi, np.pi - axis[idx]).min(1)
    sc = d < lim - 1e-9  # decided by self-collision, not by a limit
    err = np.abs(d - d_grid[idx[:, 0], idx[:, 1]])[sc]
    assert sc.sum() > 100
    assert err.mean() <= 0.005 and err.max() <= 2 * cell


def test_outside_limits_beyond_the_fold(planar):
    # q2 beyond -pi: the clip (q2 = -pi) folds link 2 exactly onto link 1, where pair gradients flip;
    # the nearest free configuration is still |q2| = threshold, reached through the limit
    d_in, _ = self_distance(planar, np.array([[0.4, -3.0]]))
    threshold = 3.0 + d_in[0]  # self-collision starts at |q2| = threshold (about 2.46 rad)
    q = np.array([[1.1861, -3.2220], [0.19, -3.204], [0.3, 3.3]])
    d, g = self_distance(planar, q)
    assert np.allclose(d, -(np.abs(q[:, 1]) - threshold), atol=1e-4)
    assert np.allclose(np.abs(g[:, 1]), 1.0, atol=1e-4)


def test_unreachable_point_is_self_only(planar):
    q = np.array([[0.3, 1.0], [0.0, 3.0]])
    d, g, qb = cspace_distance(planar, q, np.array([[9.0, 9.0]]))
    ds, gs = self_distance(planar, q)
    assert np.allclose(d[:, 0], ds) and np.allclose(g[:, 0], gs)


def test_composite_rule(planar):
    """Eq. 3 on a configuration both self-colliding and touching a point: the max of the two negatives."""
    q = np.array([[0.0, 3.0]])
    ds, _ = self_distance(planar, q)
    tip = planar.spheres(q)[0, 20, :2]
    dc, _, _ = cspace_distance(planar, q, tip[None], include_self=False)
    d, _, _ = cspace_distance(planar, q, tip[None])
    assert ds[0] < 0 and dc[0, 0] < 0
    assert np.isclose(d[0, 0], max(ds[0], dc[0, 0]))
