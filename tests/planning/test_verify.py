"""planning/verify.py: a path is judged by the exact checker at every sampled state, between waypoints too."""

import numpy as np
import pytest
import torch

import cssdf
from cssdf.errors import DofMismatchError, InvalidInputError, NonFiniteInputError, ShapeError
from cssdf.planning import verify_path
from cssdf.planning.sphere_checks import SphereChecks
from cssdf.robots.motion import densify
from cssdf.scenes.primitives import Circle
from cssdf.scenes.scene import scene_2d


@pytest.fixture(scope="module")
def planar_checker(planar):
    return cssdf.ExactChecker(planar)


def test_densify_keeps_waypoints_and_resolution():
    w = np.array([[0.0, 0.0], [0.3, 0.4], [0.3, 0.4], [1.0, 0.4]])
    states, seg = densify(w, 0.01)
    assert (
        np.abs(np.diff(states, axis=0)).max() <= 0.01 + 1e-12
        and np.linalg.norm(np.diff(states, axis=0), axis=1).max() <= 0.01 + 1e-12
    )
    for k, wk in enumerate(w):
        assert np.isclose(states, wk).all(1).any(), k  # every waypoint is a checked state
    assert seg[0] == 0 and seg[-1] == 2 and np.all(np.diff(seg) >= 0)
    assert len(densify(w[:1], 0.01)[0]) == 1


def _obstacle_in_the_middle(planar, checker):
    """A circle the arm sweeps through between two free waypoints; the waypoints themselves are free."""
    a, b = np.array([-0.8, 0.0]), np.array([0.8, 0.0])
    mid = planar.spheres(np.zeros(2))[-1, :2]  # the tip sphere at q = 0 (between a and b)
    scene = scene_2d([Circle(center=mid, radius=0.05)])
    assert not checker.scene_collision(np.stack([a, b]), scene).any() and checker.scene_collision(np.zeros(2), scene)
    return a, b, scene


def test_collision_between_free_waypoints_is_found(planar, planar_checker):
    a, b, scene = _obstacle_in_the_middle(planar, planar_checker)
    res = verify_path(planar_checker, np.stack([a, b]), scene=scene)
    assert not res.ok and res.first_bad_segment == 0 and res.reason == "obstacle"
    coarse = verify_path(planar_checker, np.stack([a, b]), scene=scene, resolution=2.0)  # only the waypoints
    assert coarse.ok and coarse.states_checked == 2
    cloud = scene.point_cloud(0.01)
    assert verify_path(planar_checker, np.stack([a, b]), points=cloud).reason == "obstacle"


def test_free_path_and_later_segments(planar, planar_checker):
    a, b, scene = _obstacle_in_the_middle(planar, planar_checker)
    path = np.stack([a, a + [0, 1.0], b + [0, 1.0], b])  # around the circle: the elbow bent
    states = densify(path, 0.01)[0]
    free = (
        ~planar_checker.scene_collision(states, scene)
        & ~planar_checker.self_collision(states)
        & planar.within_limits(states)
    )
    res = verify_path(planar_checker, path, scene=scene, certify=False)
    assert free.all() and res.ok  # every sampled state free by the checker: the path is
    assert res.states_checked == len(states) and res.first_bad_segment == -1 and res.reason == ""
    res2 = verify_path(planar_checker, np.stack([a + [0, 1.0], a, b]), scene=scene)
    assert not res2.ok and res2.first_bad_segment == 1  # the first segment is clear, the second sweeps the circle


def test_limits_and_self_collision(planar, planar_checker):
    hi = planar.upper.numpy()
    res = verify_path(planar_checker, np.stack([hi - 0.1, hi + 0.1]))
    assert not res.ok and res.reason == "joint limits" and res.first_bad_segment == 0
    q_self = planar.sample_configurations(2000, torch.Generator().manual_seed(1)).numpy()
    q_self = q_self[np.asarray(planar_checker.self_collision(q_self))][:1]
    assert len(q_self) == 1  # 413 of the 2000 draws self-collide
    res = verify_path(planar_checker, np.stack([q_self[0], q_self[0]]))
    assert not res.ok and res.reason == "self-collision"


def test_panda_path_through_the_shelf():
    robot = cssdf.load_robot("panda")
    checker = cssdf.ExactChecker(robot)
    scene = cssdf.Scene.benchmark("bookshelf_small")
    problems = cssdf.load_problems("robometrics-demo")
    start = problems[0].start
    res = verify_path(checker, np.stack([start, start]), scene=problems[0].scene)
    assert res.ok == (not bool(checker.scene_collision(start, problems[0].scene)))
    q = robot.sample_configurations(400, torch.Generator().manual_seed(2)).numpy()
    hit = q[np.asarray(checker.scene_collision(q, scene))][0]
    res = verify_path(checker, np.stack([robot.home.numpy(), hit]), scene=scene, resolution=0.05)
    assert not res.ok and res.first_bad_segment == 0 and res.reason in ("obstacle", "self-collision", "joint limits")


@pytest.mark.parametrize(
    "waypoints, kw, err, msg",
    [
        (np.zeros(2), {}, ShapeError, r"^waypoints must have shape \(K, 2\)"),
        (np.zeros((3, 7)), {}, DofMismatchError, r"^waypoints has 7 joints"),
        (np.array([[0.0, np.nan]]), {}, NonFiniteInputError, r"^waypoints contains NaN"),
        (np.zeros((2, 2)), {"resolution": 0}, InvalidInputError, r"^resolution must be a number > 0"),
        (
            np.zeros((2, 2)),
            {"points": np.zeros((1, 2)), "scene": scene_2d([])},
            InvalidInputError,
            r"^give the obstacles as a scene or as points",
        ),
    ],
)
def test_bad_input(planar_checker, waypoints, kw, err, msg):
    with pytest.raises(err, match=msg):
        verify_path(planar_checker, waypoints, **kw)


def _random_segments(robot, n, length, seed):
    gen = torch.Generator().manual_seed(seed)
    a = robot.sample_configurations(n, generator=gen).double()
    d = torch.randn(n, robot.dof, generator=gen, dtype=torch.float64)
    b = a + length * d / d.norm(dim=1, keepdim=True) * torch.rand(n, 1, generator=gen, dtype=torch.float64)
    return a.numpy(), b.numpy()


@pytest.mark.parametrize(
    "name, obstacles, n, length, resolution",
    [("planar2", "circles", 60, 0.3, 0.002), ("panda", "bookshelf_small", 8, 0.15, 0.005)],
)
def test_certified_segments_are_free_when_sampled_finely(name, obstacles, n, length, resolution):
    """Soundness: every segment the sphere-model certificate passes is free when sampled finely by the
    exact checker, and it passes a good share of short free segments (else it would be no use). Panda:
    a few segments, against the scene only (its cloud against the meshes costs ~170 ms a state)."""
    from cssdf.planning.verify import certified_segments

    robot = cssdf.load_robot(name)
    checker = cssdf.ExactChecker(robot)
    circles = [Circle(center=np.array([1.2, 0.9]), radius=0.3), Circle(center=np.array([-1.0, -1.4]), radius=0.4)]
    scene = scene_2d(circles) if obstacles == "circles" else cssdf.Scene.benchmark(obstacles)
    a, b = _random_segments(robot, n, length, 3)
    ok = np.array([certified_segments(robot, np.stack([x, y]), scene=scene)[0] for x, y in zip(a, b)])
    dense = np.array(
        [
            verify_path(checker, np.stack([x, y]), scene=scene, resolution=resolution, certify=False).ok
            for x, y in zip(a, b)
        ]
    )
    assert not (ok & ~dense).any()  # never certifies a colliding segment
    assert ok.sum() >= 0.3 * dense.sum() and ok.any()
    if name == "panda":
        return
    cloud = scene.point_cloud(0.02)
    ok_pts = np.array([certified_segments(robot, np.stack([x, y]), points=cloud)[0] for x, y in zip(a, b)])
    dense_pts = np.array(
        [
            verify_path(checker, np.stack([x, y]), points=cloud, resolution=resolution, certify=False).ok
            for x, y in zip(a, b)
        ]
    )
    assert not (ok_pts & ~dense_pts).any()


def test_certify_changes_the_work_not_the_verdict(planar, planar_checker):
    a, b, scene = _obstacle_in_the_middle(planar, planar_checker)
    paths = [np.stack([a, a + [0, 1.0], b + [0, 1.0], b]), np.stack([a + [0, 1.0], a, b]), np.stack([a, b])]
    for path in paths:
        fast, slow = (
            verify_path(planar_checker, path, scene=scene),
            verify_path(planar_checker, path, scene=scene, certify=False),
        )
        assert (fast.ok, fast.first_bad_segment, fast.reason) == (slow.ok, slow.first_bad_segment, slow.reason)
        assert fast.states_checked <= slow.states_checked
    free = verify_path(planar_checker, paths[0], scene=scene)
    assert free.ok and free.segments_certified >= 1 and free.states_checked < len(densify(paths[0], 0.01)[0])


def test_checks_of_another_robot_are_refused():
    planar = cssdf.load_robot("planar2")
    checker = cssdf.ExactChecker(planar)
    with pytest.raises(InvalidInputError, match="checker's robot"):
        verify_path(checker, np.zeros((2, 2)), checks=SphereChecks(cssdf.load_robot("panda")))
