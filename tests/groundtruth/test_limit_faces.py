"""The self term on the faces and corners of the joint box, where projections start at a symmetric
configuration: the label is the distance to the free set (grid / adversarial search), never ``-cap``."""

import warnings

import numpy as np

from cssdf.errors import OracleSearchWarning
from cssdf.groundtruth import self_distance
from cssdf.groundtruth.brute_force import grid_axes, self_grid, signed_edt
from cssdf.groundtruth.oracle import failed_searches

N = 1024


def _face_configurations(robot, n, rng):
    """``n`` configurations per face of the box (one joint at a limit, the others uniform) and the corners."""
    lo, hi = robot.lower.double().numpy(), robot.upper.double().numpy()
    rows = []
    for j in range(robot.dof):
        for at in (lo[j], hi[j]):
            q = lo + (hi - lo) * rng.random((n, robot.dof))
            q[:, j] = at
            rows.append(q)
    corners = np.array(np.meshgrid(*[(lo[j], hi[j]) for j in range(robot.dof)])).reshape(robot.dof, -1).T
    return np.concatenate(rows + [corners[: 4 * n]])


def test_planar_faces_and_corners_match_the_grid(planar):
    rng = np.random.default_rng(4)
    q = _face_configurations(planar, 40, rng)
    q = np.concatenate([q, [[1.5, -np.pi], [1.5, np.pi]]])  # the reported folded configurations
    with warnings.catch_warnings():
        warnings.simplefilter("error", OracleSearchWarning)  # a failed search fails the test
        d, _ = self_distance(planar, q)
    assert np.all(np.abs(d) < planar.cspace.cap - 1e-6)
    axis, cell = grid_axes(planar, N)
    d_grid = signed_edt(self_grid(planar, N), cell)  # the grid is the box: distances within the limits
    idx = np.clip(np.round((q + np.pi) / (2 * np.pi) * (N - 1)).astype(int), 0, N - 1)
    colliding = d < 0  # on a face a free configuration's d_s is 0 (the limit); colliding ones are compared
    assert colliding.sum() >= 20
    err = np.abs(d - d_grid[idx[:, 0], idx[:, 1]])[colliding]
    assert err.max() <= 2 * cell, err.max()
    assert np.allclose(d[-2:], -0.6797, atol=2e-3)


def test_panda_limit_faces_are_witnessed_and_not_beaten(panda):
    """Self-colliding configurations on Panda limit faces: the label is a verified free configuration's
    distance, and no free configuration of the box nearer than it turns up in an adversarial search."""
    rng = np.random.default_rng(8)
    q = _face_configurations(panda, 60, rng)
    coll = np.asarray(panda.self_collision(q))
    q = q[coll][:40]
    assert len(q) >= 20
    with warnings.catch_warnings():
        warnings.simplefilter("error", OracleSearchWarning)
        d, g = self_distance(panda, q)
    assert np.all(d < 0) and np.all(d > -panda.cspace.cap + 1e-6)
    qb = q - d[:, None] * g  # the witness (eq. truth-gen)
    assert not np.asarray(panda.self_collision(qb)).any()
    lo, hi = panda.lower.double().numpy(), panda.upper.double().numpy()
    assert np.all((qb >= lo - 1e-9) & (qb <= hi + 1e-9))
    # adversarial: free configurations drawn inside the ball of radius |d| * 0.97 around each q
    for qi, di in zip(q, d):
        u = rng.standard_normal((3000, panda.dof))
        u *= (rng.random(3000) ** (1 / panda.dof) * 0.97 * abs(di) / np.linalg.norm(u, axis=1))[:, None]
        cand = np.clip(qi + u, lo, hi)
        assert np.asarray(panda.self_collision(cand)).all(), f"a free configuration nearer than {-di:.3f} rad"


def test_unknown_is_nan_and_counted():
    assert failed_searches(np.array([0.1, np.nan, -1.0])) == 1
