"""cssdf.ik: poses of free configurations among the bookshelf are solved, free by the exact checker and at
tolerance; distinct solutions, the nearest to ``near`` first; failures say why; bad input is typed."""

import warnings

import numpy as np
import pytest
import torch

import cssdf
from cssdf.errors import InputWarning, InvalidInputError, NonFiniteInputError, ShapeError
from cssdf.planning.ik.solver import DISTINCT
from cssdf.scenes.primitives import Box


@pytest.fixture(scope="module")
def field():
    return cssdf.load_field("panda")


@pytest.fixture(scope="module")
def shelf():
    scene = cssdf.Scene.benchmark("bookshelf_small")
    return scene, scene.point_cloud(0.02)


@pytest.fixture(scope="module")
def free_near_shelf(field, panda_checker, shelf):
    """Configurations free by the exact checker within 5 cm of the shelf (the test's draw, seed 0)."""
    scene, _ = shelf
    g = torch.Generator().manual_seed(0)
    out = []
    while len(out) < 12:
        q = field.robot.sample_configurations(200, g).double().numpy()
        d = np.asarray(panda_checker.min_distance(q, scene))
        out += list(q[(d > 0) & (d < 0.05) & ~np.asarray(panda_checker.self_collision(q))])
    return np.array(out[:12])


def _errors(robot, q, T, frame=None):
    got = robot.frame_pose(q, frame)
    angle = np.arccos(np.clip((np.trace(got[:3, :3].T @ T[:3, :3]) - 1) / 2, -1, 1))
    return float(np.linalg.norm(got[:3, 3] - T[:3, 3])), float(angle)


def test_poses_of_free_states_near_the_shelf_are_solved_and_free(field, panda_checker, shelf, free_near_shelf):
    scene, pts = shelf
    for q in free_near_shelf:
        T = field.robot.frame_pose(q)
        r = cssdf.ik(field, T, pts, scene=scene)
        assert r.success, r.info
        s = r.best
        p_err, r_err = _errors(field.robot, s, T)
        assert p_err <= 1e-3 + 1e-12 and r_err <= 1e-2 + 1e-12
        assert abs(p_err - r.position_error[0]) < 1e-9 and abs(r_err - r.orientation_error[0]) < 1e-9
        assert not bool(panda_checker.scene_collision(s, scene)) and not bool(panda_checker.self_collision(s))
        assert np.all(s >= field.robot.lower.numpy() - 1e-9) and np.all(s <= field.robot.upper.numpy() + 1e-9)
        assert r.meets_margin[0] == (r.clearance[0] >= 0.01)


def test_several_solutions_are_distinct_and_the_nearest_comes_first(field, free_near_shelf):
    T = field.robot.frame_pose(free_near_shelf[0])
    near = free_near_shelf[0] + 0.05
    r = cssdf.ik(field, T, max_solutions=4, near=near, seeds=64)
    assert r.success and len(r.solutions) >= 2
    for i in range(len(r.solutions)):
        for j in range(i):
            assert np.abs(r.solutions[i] - r.solutions[j]).max() >= DISTINCT
    at = r.meets_margin
    d = np.abs(r.solutions - near).sum(1)
    assert np.all(np.diff(d[at]) >= 0)  # best first: the margin's solutions by distance to near


def test_margin_is_kept_by_pushing_along_the_null_space(field, free_near_shelf, shelf):
    scene, pts = shelf
    T = field.robot.frame_pose(free_near_shelf[1])
    r = cssdf.ik(field, T, pts, scene=scene, margin=0.05, max_solutions=2)
    assert r.success
    for q, d, meets in zip(r.solutions, r.clearance, r.meets_margin):
        got = field.robot.frame_pose(q)
        assert np.linalg.norm(got[:3, 3] - T[:3, 3]) <= 1e-3
        if meets:
            exact = float(field.query(q.astype(np.float32), pts, grad=False).distance)
            assert exact >= 0.05 - 1e-6 and d >= 0.05


def test_an_unreachable_pose_and_a_pose_inside_an_obstacle_say_why(field):
    far = np.eye(4)
    far[:3, 3] = [3.0, 0.0, 0.5]  # the Panda reaches ~0.85 m
    r = cssdf.ik(field, far, seeds=16)
    assert not r.success and r.info["failure"] == "unreachable" and "unreachable at tolerance" in r.info["reason"]
    with pytest.raises(IndexError, match="unreachable"):
        r.best
    q = field.robot.home.double().numpy()
    T = field.robot.frame_pose(q)
    box = cssdf.Scene((Box(np.full(3, 0.3), cssdf.Pose(T[:3, 3])),), 3, "around the hand")
    r = cssdf.ik(field, T, box.point_cloud(0.02), scene=box, seeds=16)
    assert not r.success and r.info["failure"] == "collision" and "collision-free" in r.info["reason"]
    assert r.solutions.shape == (0, 7)


def test_target_forms_agree_and_a_frame_can_be_named(field):
    q = np.array([0.1, -0.4, 0.2, -2.0, 0.1, 1.8, 0.6])
    T = field.robot.frame_pose(q)
    pose = cssdf.Pose.from_matrix(T)
    from scipy.spatial.transform import Rotation

    xyzw = Rotation.from_matrix(T[:3, :3]).as_quat()
    for target in (T, pose, np.concatenate([T[:3, 3], xyzw])):
        r = cssdf.ik(field, target)
        assert r.success and _errors(field.robot, r.best, T)[0] <= 1e-3
    r = cssdf.ik(field, T[:3, 3])  # a position alone: any orientation
    assert r.success and r.orientation_error[0] == 0.0
    T4 = field.robot.frame_pose(q, "panda_link4")
    r = cssdf.ik(field, T4, frame="panda_link4")
    assert r.success and r.info["frame"] == "panda_link4" and _errors(field.robot, r.best, T4, "panda_link4")[0] <= 1e-3


def test_planar_positions(planar):
    field = cssdf.load_field("planar2")
    r = cssdf.ik(field, np.array([3.0, 3.0]), max_solutions=2)
    assert r.success and len(r.solutions) == 2  # elbow up and elbow down
    for q in r.solutions:
        assert np.linalg.norm(planar.frame_pose(q)[:2, 3] - [3.0, 3.0]) <= 1e-3
    with pytest.raises(InvalidInputError, match="planar robot"):
        cssdf.ik(field, np.eye(4))


def test_bad_input_is_typed(field):
    T = field.robot.frame_pose(field.robot.home.double().numpy())
    with pytest.raises(NonFiniteInputError):
        cssdf.ik(field, np.full((4, 4), np.nan))
    with pytest.raises(ShapeError, match="shape"):
        cssdf.ik(field, np.zeros(5))
    with pytest.raises(InvalidInputError, match="valid frames: .*panda_hand_tcp"):
        cssdf.ik(field, T, frame="gripper")
    bad = T.copy()
    bad[:3, :3] *= 1.1
    with pytest.raises(InvalidInputError, match="not a rotation"):
        cssdf.ik(field, bad)
    with pytest.raises(InvalidInputError, match="norm"):
        cssdf.ik(field, np.array([0.4, 0.0, 0.5, 0.0, 0.0, 0.0, 2.0]))
    with pytest.warns(InputWarning, match="normalised"):
        r = cssdf.ik(field, np.concatenate([T[:3, 3], [0.707, 0.0, 0.0, 0.707]]))  # a quaternion typed short
    assert r.info["seeds"] >= 1
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        cssdf.ik(field, cssdf.Pose.from_matrix(T))  # a unit quaternion: no warning
    for kw in ({"seeds": 0}, {"margin": -1.0}, {"position_tol": 0.0}, {"max_solutions": 1.5}, {"time_limit": np.inf}):
        with pytest.raises(InvalidInputError):
            cssdf.ik(field, T, **kw)
    with pytest.raises(ShapeError, match="position \\(3,\\) and rotation \\(3, 3\\)"):
        cssdf.ik(field, cssdf.Pose(np.zeros(2)))
    with pytest.raises(InvalidInputError, match="DistanceField"):
        cssdf.ik(field.robot, T)
    with pytest.raises(InvalidInputError, match=r"shape \(N, 3\)"):
        cssdf.ik(field, T, np.zeros((3, 2)))
