"""cssdf.plan: every method returns a verified trajectory or a reason; bad input is answered clearly."""

import pickle

import numpy as np
import pytest

import cssdf
from cssdf.errors import DofMismatchError, EndpointError, InputWarning, InvalidInputError, NonFiniteInputError
from cssdf.experiments.planning import collision_rate
from cssdf.robots.motion import motion_limits
from cssdf.planning.planner import MAX_STEP
from cssdf.scenes import read_problems, write_problems
from cssdf.scenes.primitives import Circle
from cssdf.scenes.scene import scene_2d


@pytest.fixture(scope="module")
def field():
    return cssdf.load_field("planar2")


@pytest.fixture(scope="module")
def problem(planar_problems):
    return planar_problems[0]


def _check_output(field, r, start, goal, scene):
    assert r.success, r.info.get("reason")
    w, t = r.waypoints, r.times
    assert np.allclose(w[0], start) and np.allclose(w[-1], goal)
    assert np.linalg.norm(np.diff(w, axis=0), axis=1).max() <= MAX_STEP + 1e-9
    assert np.all(np.diff(t) > 0) and t[0] == 0
    lim = motion_limits(field.robot)
    v = np.abs(np.diff(w, axis=0)) / np.diff(t)[:, None]
    assert np.all(v <= lim.velocity * 1.01)  # mean speed over every step within the limits
    assert np.all(w >= lim.lower - 1e-9) and np.all(w <= lim.upper + 1e-9)
    assert collision_rate(cssdf.ExactChecker(field.robot), w, scene) == 0.0
    assert r.info["verification"]["ok"]


@pytest.mark.parametrize("method", ["sampling", "sampling+opt", "safe-opt", "ompl:RRTConnect"])
def test_every_method_returns_a_verified_trajectory(field, problem, method):
    scene = problem.scene
    r = cssdf.plan(field, problem.start, problem.goal, problem.points(), scene=scene, method=method, seed=0)
    _check_output(field, r, problem.start, problem.goal, scene)
    assert r.method == method and r.planning_time_s > 0


def test_safe_optimisation_is_shorter_than_sampling(field, problem):
    scene = problem.scene
    pts = problem.points()
    a = cssdf.plan(field, problem.start, problem.goal, pts, scene=scene, method="sampling", seed=0)
    b = cssdf.plan(field, problem.start, problem.goal, pts, scene=scene, method="safe-opt", seed=0)
    assert b.length <= a.length * 1.001


def test_nonsafe_output_that_collides_is_replaced_by_the_verified_path(field, planar_problems):
    """The non-safe optimiser cuts corners through obstacles; the check refuses such an output and the
    verified sampling path is returned instead (found on at least one of a few seeded problems)."""
    ch = cssdf.ExactChecker(field.robot)
    replaced = 0
    for p in planar_problems:
        scene = p.scene
        r = cssdf.plan(field, p.start, p.goal, p.points(), scene=scene, method="sampling+opt", seed=0)
        _check_output(field, r, p.start, p.goal, scene)
        if collision_rate(ch, r.info["candidates"][0], scene) > 0:
            assert "fell back to the verified sampling path" in r.info["repairs"]
            replaced += 1
    assert replaced >= 1


def test_without_obstacles_and_with_an_empty_cloud(field):
    start, goal = np.array([-1.0, 0.5]), np.array([1.0, 0.2])
    for pts in (None, np.zeros((0, 2))):
        r = cssdf.plan(field, start, goal, pts, method="safe-opt", seed=0)
        assert r.success, r.info.get("reason")


def test_bad_ends_are_typed_errors_naming_which(field):
    scene = scene_2d([Circle(np.array([3.0, 0.0]), 0.5)])
    pts = scene.point_cloud(0.1)
    with pytest.raises(EndpointError, match="start is in collision by the exact checker") as e:
        cssdf.plan(field, np.array([0.0, 0.0]), np.array([1.5, 0.0]), pts, scene=scene)
    assert e.value.which == "start"
    with pytest.raises(EndpointError, match=r"goal is outside the joint limits \(joint 0\)") as e:
        cssdf.plan(field, np.array([1.5, 0.0]), np.array([4.0, 0.0]), pts, scene=scene)
    assert e.value.which == "goal"


def test_failures_carry_a_reason(field):
    # a circle whose near edge the first link touches at q0 = 0.59 rad for every q1: the free C-space is cut
    # in two, start and goal on either side
    scene = scene_2d([Circle(np.array([3.0, 2.0]), 0.6)])
    r = cssdf.plan(
        field, np.array([-1.0, 0.5]), np.array([1.0, 0.2]), scene.point_cloud(0.1), scene=scene, time_limit=0.2
    )
    assert not r.success and "RRTConnect found no path" in r.info["reason"]
    assert r.waypoints.shape == (1, 2)


def test_malformed_input_raises_typed_errors(field):
    pts = np.zeros((0, 2))
    with pytest.raises(NonFiniteInputError):
        cssdf.plan(field, np.array([np.nan, 0.0]), np.zeros(2), pts)
    with pytest.raises(DofMismatchError):
        cssdf.plan(field, np.zeros(3), np.zeros(2), pts)
    with pytest.raises(InvalidInputError, match="unknown method 'rrt'; valid: sampling"):
        cssdf.plan(field, np.zeros(2), np.ones(2), pts, method="rrt")
    with pytest.raises(InvalidInputError, match="margin"):
        cssdf.plan(field, np.zeros(2), np.ones(2), pts, margin=-1.0)
    with pytest.raises(InvalidInputError, match="time_limit"):
        cssdf.plan(field, np.zeros(2), np.ones(2), pts, time_limit=0)
    with pytest.raises(NonFiniteInputError, match="float32"):
        cssdf.plan(field, np.zeros(2), np.ones(2), np.full((3, 2), 1e300))
    with pytest.raises(InvalidInputError, match="rrt"):
        cssdf.plan(field, np.zeros(2), np.ones(2), pts, rrt={"clearance": 0.01})


def test_cloud_rows_with_nan_are_dropped_with_a_warning(field):
    scene = scene_2d([Circle(np.array([-3.0, -3.0]), 0.6)])
    pts = scene.point_cloud(0.1)
    bad = np.concatenate([pts, np.full((2, 2), np.nan), [[np.inf, 0.0]]])
    with pytest.warns(InputWarning, match="3 of .* rows hold NaN or inf and were dropped"):
        r = cssdf.plan(field, np.array([-1.0, 0.5]), np.array([1.0, 0.2]), bad, scene=scene, method="sampling", seed=0)
    assert r.success


def test_a_changed_cloud_is_never_met_by_the_old_structure(field):
    """The planner keeps the last cloud's proximity structure; a cloud edited in place (one point moved onto
    the straight line) must be seen: the second plan avoids the new obstacle."""
    start, goal = np.array([0.3, 0.0]), np.array([-0.3, 0.0])  # rotating joint 0 through 0.6 rad
    pts = np.array([[-6.0, -6.0], [-6.0, -5.9]])
    a = cssdf.plan(field, start, goal, pts, method="sampling", seed=0)
    assert a.success and len(a.info["sampling"]) and a.info["sampling"]["raw_nodes"] == 2  # the straight line
    pts[0] = [3.9, 0.0]  # on the arm's sweep near q0 = 0
    b = cssdf.plan(field, start, goal, pts, method="sampling", seed=0)
    assert b.success and b.info["sampling"]["raw_nodes"] > 2
    assert collision_rate(cssdf.ExactChecker(field.robot), b.waypoints, scene_2d([Circle(pts[0], 0.01)])) == 0.0


def test_problem_file_round_trip(tmp_path, planar_problems):
    probs = planar_problems[:2]
    write_problems(probs, tmp_path / "p.json")
    back = read_problems(tmp_path / "p.json")
    assert [p.name for p in back] == [p.name for p in probs]
    assert np.array_equal(back[0].start, probs[0].start) and len(back[0].scene) == len(probs[0].scene)
    assert np.array_equal(back[0].points(), probs[0].points())
    ch = cssdf.ExactChecker(cssdf.load_robot("planar2"))
    for p in back:
        sc = p.scene
        assert not ch.scene_collision(np.stack([p.start, p.goal]), sc).any()


def test_cssdf_planning_plan_is_the_function_not_a_module():
    import types

    import cssdf.planning

    assert isinstance(cssdf.planning.plan, types.FunctionType) and cssdf.planning.plan is cssdf.plan


def test_a_scene_of_the_wrong_dimension_and_endpoint_errors_pickle(field):
    with pytest.raises(InvalidInputError, match="3-D, the robot's workspace 2-D"):
        cssdf.plan(field, np.zeros(2), np.ones(2), None, scene=cssdf.Scene.benchmark("box"))
    e = pickle.loads(pickle.dumps(EndpointError("goal", "outside the joint limits (joint 0)")))
    assert e.which == "goal" and str(e) == "goal is outside the joint limits (joint 0)"


def test_a_goal_set_is_planned_to_its_first_valid_goal(field):
    start = np.array([-1.0, 0.5])
    scene = scene_2d(
        [Circle(np.array([3.0 * np.cos(2.0) + 3.0 * np.cos(2.3), 3.0 * np.sin(2.0) + 3.0 * np.sin(2.3)]), 0.5)]
    )
    pts = scene.point_cloud(0.05)
    goals = np.array([[2.0, 0.3], [1.0, 0.2]])  # the first puts the tip inside the circle
    r = cssdf.plan(field, start, goals, pts, scene=scene, method="sampling", seed=0)
    assert r.success and np.allclose(r.waypoints[-1], goals[1]) and r.info["goal"] == goals[1].tolist()
    assert r.info["goal_index"] == 1 and list(r.info["skipped_goals"]) == [0]  # indices into the set given
    with pytest.raises(EndpointError, match="every goal of the set"):
        cssdf.plan(field, start, goals[:1].repeat(2, 0), pts, scene=scene)
    with pytest.raises(InvalidInputError, match="goal_frame is for a pose goal"):
        cssdf.plan(field, start, goals[1], goal_frame="tip")


def test_a_4x4_array_that_looks_like_a_pose_is_refused():
    panda = cssdf.load_field("panda")
    q = panda.robot.home.double().numpy()
    with pytest.raises(InvalidInputError, match="looks like a 4x4 pose: a pose goal is a cssdf.Pose"):
        cssdf.plan(panda, q, panda.robot.frame_pose(q))


def test_a_pose_goal_is_planned_to_through_ik(demo_problems):
    panda = cssdf.load_field("panda")
    p = demo_problems[2]
    pose, frame = p.pose_goal()
    pts = p.scene.point_cloud(0.02)
    r = cssdf.plan(panda, p.start, pose, pts, scene=p.scene, goal_frame=frame, method="sampling")
    assert r.success, r.info.get("reason")
    T = panda.robot.frame_pose(r.waypoints[-1], frame)
    assert np.linalg.norm(T[:3, 3] - pose.position) <= 1e-3 and r.info["ik"]["frame"] == frame
    assert collision_rate(cssdf.ExactChecker(panda.robot), r.waypoints, p.scene) == 0.0
    far = cssdf.Pose(np.array([3.0, 0.0, 0.5]))
    with pytest.raises(EndpointError, match="no IK solution: unreachable") as e:
        cssdf.plan(panda, p.start, far, pts, scene=p.scene)
    assert e.value.which == "goal"
