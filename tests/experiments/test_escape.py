"""The escape sets of a planar arm among a moving obstacle (experiments/escape.py)."""

import numpy as np
import pytest
import torch

import cssdf
from cssdf.control.simulate import MovingObstacle
from cssdf.errors import InvalidInputError
from cssdf.experiments.escape import escape_sets


@pytest.fixture(scope="module")
def robot():
    return cssdf.load_robot("planar2")


def _clear(robot, obstacle, q, t):
    sph = robot.spheres(torch.as_tensor(np.atleast_2d(q), dtype=torch.float32)).numpy()[0]
    sph = sph[robot.sphere_body.numpy() >= 0]
    prim = obstacle.at(t)
    return prim is None or bool((prim.sdf(sph[:, :2]) > sph[:, 2]).all())


def test_escape_sets_follow_one_step_at_the_speed_limit(robot):
    """A square sweeping down over the arm's right half: a cell is escapable exactly when it is free and
    a neighbour (one step at the speed limit) is escapable at the next step; free cells after it left."""
    obs = MovingObstacle(np.array([1.0, 1.0]), np.array([2.5, 3.0]), np.array([0.0, -4.0]), 0.0, 1.5)
    dt = 0.1  # 0.2 rad cells: a small grid
    sets = escape_sets(robot, obs, dt)
    K = len(sets.escapable) - 1
    assert K == 16 and sets.escapable.shape == sets.free.shape == (K + 1, len(sets.axis), len(sets.axis))
    assert np.array_equal(sets.escapable[K], sets.free[K])
    assert (sets.escapable <= sets.free).all()
    G = len(sets.axis)
    rng = np.random.default_rng(0)
    for _ in range(200):  # the recursion, cell by cell
        k, i, j = int(rng.integers(K)), int(rng.integers(G)), int(rng.integers(G))
        nb = sets.escapable[k + 1][max(i - 1, 0) : i + 2, max(j - 1, 0) : j + 2].any()
        assert sets.escapable[k, i, j] == (sets.free[k, i, j] and nb)
    # free agrees with the spheres against the square at that time
    for _ in range(50):
        k, i, j = int(rng.integers(K + 1)), int(rng.integers(G)), int(rng.integers(G))
        q = np.array([sets.axis[i], sets.axis[j]])
        if not robot.self_collision(q[None])[0]:
            assert sets.free[k, i, j] == _clear(robot, obs, q, k * dt)
    # the square sweeps through the arm's reach: some free cells are doomed, and most are not
    doomed = sets.free[0] & ~sets.escapable[0]
    assert doomed.any() and sets.escapable[0].sum() > doomed.sum()
    # escapable_until along a trajectory that stays in a doomed cell
    i, j = np.argwhere(doomed)[0]
    still = np.tile([sets.axis[i], sets.axis[j]], (K + 1, 1))
    assert sets.escapable_until(still) == -1
    free_cell = np.argwhere(sets.escapable.all(0))[0]
    assert sets.escapable_until(np.tile(sets.axis[free_cell], (K + 1, 1))) == K
    late = np.argwhere(sets.escapable[:4].all(0) & ~sets.escapable[4])[0]  # doomed from step 4 on if it stays
    assert sets.escapable_until(np.tile(sets.axis[late], (K + 1, 1))) == 3


def test_escape_sets_bad_input(robot):
    with pytest.raises(InvalidInputError, match="finite until"):
        escape_sets(robot, MovingObstacle(np.array([1.0, 1.0]), np.zeros(2), np.zeros(2)), 0.1)
    with pytest.raises(InvalidInputError, match="2-joint"):
        escape_sets(cssdf.load_robot("panda"), MovingObstacle(np.ones(3), np.zeros(3), np.zeros(3), 0.0, 1.0), 0.1)
