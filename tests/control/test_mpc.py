"""SafeMPC: the QP is the paper's problem, the barrier holds, bad input is answered clearly."""

import numpy as np
import pytest

import cssdf
from cssdf.control import SafeMPC
from cssdf.control.qp import SparseQP
from cssdf.errors import DofMismatchError, InvalidInputError, NonFiniteInputError, ShapeError
from cssdf.scenes.primitives import Circle
from cssdf.scenes.scene import scene_2d


@pytest.fixture(scope="module")
def field():
    return cssdf.load_field("planar2")


def test_qp_tracks_and_builds_the_paper_rows():
    n, H, dt = 2, 5, 0.1
    qp = SparseQP(n, H, dt, np.eye(n), 1e-6 * np.eye(n), np.full(n, 10.0), np.full(n, -5.0), np.full(n, 5.0))
    q, goal = np.zeros(n), np.array([0.3, -0.2])
    res = qp.solve(q, np.tile(goal, (H, 1)), np.zeros((H, n)), np.full(H, -np.inf), None)
    u = res.x[: H * n].reshape(H, n)
    assert np.allclose(q + dt * u[0], goal, atol=1e-3)  # one step reaches the goal when nothing binds
    x = res.x[H * n : 2 * H * n].reshape(H, n)
    assert np.allclose(x, q + dt * np.cumsum(u, 0), atol=1e-4)  # the dynamics rows
    # a safety row that binds: g^T u_0 >= 2 with g = e_1 while the goal pulls the other way
    g = np.zeros((H, n))
    g[0] = [1.0, 0.0]
    rhs = np.full(H, -np.inf)
    rhs[0] = 2.0
    res = qp.solve(q, np.tile(-goal, (H, 1)), g, rhs, None)
    assert res.x[0] >= 2.0 - 1e-3


def test_barrier_row_holds_at_every_step(field):
    """The k = 0 row, the one evaluated at the measured state, holds for the applied input."""
    sc = scene_2d([Circle(np.array([4.6, 2.2]), 0.4)])
    pts = sc.point_cloud(0.05)
    mpc = SafeMPC(field, horizon=5, dt=0.01, gamma=0.05)
    q, goal = np.array([0.0, 0.3]), np.array([1.5, 0.3])
    ch = cssdf.ExactChecker(field.robot)
    for _ in range(150):
        u = mpc.step(q, goal, pts)
        info = mpc.last_info
        d = field.query(q.astype(np.float32), pts)
        if info.phi < mpc.max_distance and "fallback" not in info.status:
            assert float(np.asarray(d.gradient) @ u) >= mpc.gamma + info.rho - info.phi - 1e-3
        assert np.all(np.abs(u) <= mpc.u_max + 1e-9)
        q = q + 0.01 * u
        assert not ch.scene_collision(q, sc)
    assert info.phi > 0


def test_moves_away_from_an_approaching_obstacle(field):
    """A circle moving towards the still arm: the controller leaves the goal to keep clear."""
    mpc = SafeMPC(field, horizon=10, dt=0.01, gamma=0.05)
    ch = cssdf.ExactChecker(field.robot)
    q = np.array([0.0, 0.0])
    moved = 0.0
    for k in range(200):
        c = np.array([6.5 - 0.01 * k * 1.5, 0.5])  # 1.5 m/s towards the arm's tip along x
        sc = scene_2d([Circle(c, 0.3)])
        u = mpc.step(q, np.zeros(2), sc.point_cloud(0.05))
        q = q + 0.01 * u
        moved = max(moved, float(np.abs(q).max()))
        assert not ch.scene_collision(q, sc)
    assert moved > 0.05


def test_bad_input(field):
    with pytest.raises(InvalidInputError):
        SafeMPC(field, horizon=0)
    with pytest.raises(InvalidInputError):
        SafeMPC(field, dt=-1.0)
    with pytest.raises(ShapeError):
        SafeMPC(field, Q=np.eye(3))
    mpc = SafeMPC(field, horizon=3)
    with pytest.raises(NonFiniteInputError):
        mpc.step(np.array([np.nan, 0.0]), np.zeros(2), None)
    with pytest.raises(DofMismatchError):
        mpc.step(np.zeros(3), np.zeros(2), None)
    with pytest.raises(ShapeError):
        mpc.step(np.zeros(2), np.zeros((4, 2)), None)
    u = mpc.step(np.zeros(2), np.ones(2), np.zeros((0, 2)))  # an empty cloud: the self term only
    assert u.shape == (2,) and np.all(np.isfinite(u))
    pts = np.array([[4.0, 1.0], [np.nan, 0.0]])
    assert np.all(np.isfinite(mpc.step(np.zeros(2), np.ones(2), pts)))  # NaN rows dropped
    mpc.reset()
    assert mpc.last_info.steps == 0


def test_fallback_when_the_qp_is_infeasible(field):
    """Joint limits that cannot be met by any velocity (the state is outside them): OSQP reports
    infeasible, the documented fallback answers, counted."""
    mpc = SafeMPC(field, horizon=2, u_max=0.01)
    q = np.array([np.pi + 0.5, 0.0])  # outside the box by more than dt * u_max
    u = mpc.step(q, np.zeros(2), None)
    assert "fallback" in mpc.last_info.status and mpc.last_info.fallbacks == 1
    assert np.all(np.abs(u) <= 0.01 + 1e-12)


def test_default_truncation_covers_a_step_at_the_speed_limit(field):
    """phi is 1-Lipschitz: a state beyond the truncation stays above gamma after a step at the speed limit."""
    for H, dt in ((1, 0.01), (10, 0.05)):
        mpc = SafeMPC(field, horizon=H, dt=dt, gamma=0.05)
        assert mpc.max_distance - dt * float(np.linalg.norm(mpc.u_max)) > mpc.gamma


def test_voxel_option_downsamples_the_cloud(field):
    sc = scene_2d([Circle(np.array([4.6, 2.2]), 0.4)])
    dense = sc.point_cloud(0.005)
    q, goal = np.array([0.0, 0.3]), np.array([1.5, 0.3])
    coarse = SafeMPC(field, horizon=3, voxel=0.05)
    plain = SafeMPC(field, horizon=3)
    assert len(coarse._points(dense)) < len(dense) / 4 and len(plain._points(dense)) == len(dense)
    u = coarse.step(q, goal, dense)
    assert np.all(np.isfinite(u)) and coarse.last_info.status == "solved"
    with pytest.raises(InvalidInputError, match="voxel size"):
        SafeMPC(field, voxel=-0.01)
