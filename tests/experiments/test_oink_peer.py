"""The Oink peer (experiments/oink_peer.py): roboplan's one-step QP as a controller for run_episode. Its
answers are finite and within the URDF's velocity limits, a box seen on the arm's way turns it aside where
tracking alone runs into it (judged by cssdf's exact checker), and bad input raises cssdf's typed errors."""

import numpy as np
import pytest

pytest.importorskip("roboplan")
pytest.importorskip("roboplan.optimal_ik")

from cssdf.errors import NonFiniteInputError, PointDimensionError, ShapeError  # noqa: E402
from cssdf.experiments.mpc import setting  # noqa: E402
from cssdf.experiments.oink_peer import OinkPeer  # noqa: E402
from cssdf.robots.motion import densify, motion_limits  # noqa: E402
from cssdf.scenes.primitives import Box, Pose  # noqa: E402
from cssdf.scenes.scene import Scene  # noqa: E402

DT = 0.01
Q0 = np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8])  # the hand ~0.5 m ahead of the base, 0.6 m up
GOAL = Q0 + np.array([1.6, 0, 0, 0, 0, 0, 0])  # the hand swept 1.6 rad about the base's z axis
EMPTY = np.zeros((0, 3), np.float32)


@pytest.fixture(scope="module")
def cell():
    return setting("panda")


@pytest.fixture(scope="module")
def cell_peer(cell, panda):
    return OinkPeer(cell.static, cell.static_points, robot=panda)


def _closed_loop(peer, q, goal, points, steps):
    peer.reset()
    out = []
    for _ in range(steps):
        q = q + DT * peer.step(q, goal, points)
        out.append(q)
    return np.array(out)


def test_velocities_finite_within_limits_and_toward_the_goal(cell, cell_peer, panda, panda_checker):
    ends = np.stack([Q0, GOAL])
    assert (panda_checker.min_distance(ends, cell.static) > 0.1).all()  # the case: both clear of the cell
    u_max = motion_limits(panda).velocity
    rng = np.random.default_rng(0)
    far = Box(np.array([0.1, 0.1, 0.3]), Pose(position=np.array([-0.4, -0.6, 1.0])))  # seen, off the way
    surface = far.surface_points(0.01).astype(np.float32)
    cell_peer.reset()
    q = Q0.copy()
    for k in range(30):
        seen = surface[rng.random(len(surface)) > 0.3] + rng.normal(0, 0.003, (1, 3)).astype(np.float32)
        # both input forms: [static map, seen] and their union (the static rows told apart)
        pts = [cell.static_points, seen] if k % 2 else np.concatenate([cell.static_points, seen])
        u = cell_peer.step(q, GOAL, pts)
        assert u.shape == (7,) and np.isfinite(u).all()
        assert (np.abs(u) <= u_max).all()
        q = q + DT * u
    info = cell_peer.last_info
    assert info.steps == 30 and info.fallbacks == 0 and info.box is not None and info.rebuilds >= 1
    lo, hi = info.box
    assert (lo <= far.pose.position - far.size / 2 + 0.02).all() and (
        hi >= far.pose.position + far.size / 2 - 0.02
    ).all()
    # 30 steps at up to 2.175 rad/s on joint 1: it tracks at its limit, not crawling
    assert np.linalg.norm(Q0 - GOAL) - np.linalg.norm(q - GOAL) > 0.5


def test_a_box_in_front_of_the_arm_turns_it_aside(panda, panda_checker):
    peer = OinkPeer(Scene((), 3), robot=panda)
    full = np.asarray(peer.scene.getCurrentJointPositions(), dtype=np.float64).copy()
    full[:7] = (Q0 + GOAL) / 2
    hand = np.asarray(peer.scene.forwardKinematics(full, "panda_hand"))[:3, 3]
    box = Box(np.array([0.1, 0.1, 0.1]), Pose(position=hand))  # where the hand is half-way
    world = Scene((box,), 3)
    straight, _ = densify(np.stack([Q0, GOAL]), 0.01)
    assert panda_checker.scene_collision(straight, world).any()  # tracking alone runs into it
    seen = box.surface_points(0.01).astype(np.float32)

    blind = _closed_loop(peer, Q0, GOAL, [EMPTY, EMPTY], 150)
    assert panda_checker.scene_collision(blind, world).any()  # the peer not seeing it runs into it too

    traj = _closed_loop(peer, Q0, GOAL, [EMPTY, seen], 150)
    assert peer.last_info.fallbacks == 0
    assert not panda_checker.scene_collision(traj, world).any()
    assert float(np.min(panda_checker.min_distance(traj, world))) > 0.02  # kept about d_min (5 cm) away
    assert np.abs(traj - straight[np.linspace(0, len(straight) - 1, len(traj)).astype(int)]).max() > 0.1


def test_bad_input_raises_typed_errors(cell_peer):
    nan_q = Q0.copy()
    nan_q[2] = np.nan
    with pytest.raises(NonFiniteInputError):
        cell_peer.step(nan_q, GOAL, None)
    with pytest.raises(NonFiniteInputError):
        cell_peer.step(Q0, np.full(7, np.inf), None)
    with pytest.raises(ShapeError):
        cell_peer.step(Q0[:6], GOAL, None)
    bad = np.zeros((4, 3), np.float32)
    bad[1, 0] = np.nan
    with pytest.raises(NonFiniteInputError):
        cell_peer.step(Q0, GOAL, [EMPTY, bad])
    with pytest.raises(PointDimensionError):
        cell_peer.step(Q0, GOAL, np.zeros((5, 2), np.float32))
