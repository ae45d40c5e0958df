"""cssdf.plan: every method returns a verified trajectory or a reason; bad input is answered clearly."""

import numpy as np
import pytest

import cssdf
from cssdf.errors import DofMismatchError, InvalidInputError, NonFiniteInputError
from cssdf.experiments.planning import collision_rate
from cssdf.robots.motion import motion_limits
from cssdf.planning.planner import MAX_STEP
from cssdf.planning.problems import make_problems, read_problems, write_problems
from cssdf.scenes.primitives import Circle
from cssdf.scenes.scene import scene_2d


@pytest.fixture(scope="module")
def field():
    return cssdf.load_field("planar2")


@pytest.fixture(scope="module")
def problem():
    return make_problems("planar2", 1, seed=3)[0]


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
    scene = problem.scene()
    r = cssdf.plan(field, problem.start, problem.goal, problem.points(scene), scene=scene, method=method, seed=0)
    _check_output(field, r, problem.start, problem.goal, scene)
    assert r.method == method and r.planning_time_s > 0


def test_safe_optimisation_is_shorter_than_sampling(field, problem):
    scene = problem.scene()
    pts = problem.points(scene)
    a = cssdf.plan(field, problem.start, problem.goal, pts, scene=scene, method="sampling", seed=0)
    b = cssdf.plan(field, problem.start, problem.goal, pts, scene=scene, method="safe-opt", seed=0)
    assert b.length <= a.length * 1.001


def test_nonsafe_output_that_collides_is_replaced_by_the_verified_path(field):
    """The non-safe optimiser cuts corners through obstacles; the check refuses such an output and the
    verified sampling path is returned instead (found on at least one of a few seeded problems)."""
    ch = cssdf.ExactChecker(field.robot)
    replaced = 0
    for p in make_problems("planar2", 6, seed=11):
        scene = p.scene()
        r = cssdf.plan(field, p.start, p.goal, p.points(scene), scene=scene, method="sampling+opt", seed=0)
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


def test_failures_carry_a_reason(field):
    scene = scene_2d([Circle(np.array([3.0, 0.0]), 0.5)])
    pts = scene.point_cloud(0.1)
    r = cssdf.plan(field, np.array([0.0, 0.0]), np.array([1.5, 0.0]), pts, scene=scene)
    assert not r.success and "start is in collision" in r.info["reason"]
    r = cssdf.plan(field, np.array([1.5, 0.0]), np.array([4.0, 0.0]), pts, scene=scene)
    assert not r.success and "goal is outside the joint limits" in r.info["reason"]
    # a goal walled in: circles all around the arm's reach at that goal
    ring = scene_2d(
        [Circle(np.array([6 * np.cos(a), 6 * np.sin(a)]), 0.6) for a in np.linspace(0, 2 * np.pi, 40, endpoint=False)]
    )
    r = cssdf.plan(field, np.array([0.0, 0.0]), np.array([3.0, 0.0]), ring.point_cloud(0.1), scene=ring, time_limit=0.2)
    assert not r.success and r.info["reason"]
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
    with pytest.raises(InvalidInputError):
        cssdf.plan(field, np.zeros(2), np.ones(2), np.full((3, 2), np.nan))


def test_problem_file_round_trip(tmp_path):
    probs = make_problems("planar2", 2, seed=1)
    write_problems(probs, tmp_path / "p.json")
    back = read_problems(tmp_path / "p.json")
    assert [p.name for p in back] == [p.name for p in probs]
    assert np.array_equal(back[0].start, probs[0].start) and len(back[0].scene()) == len(probs[0].scene())
    assert np.array_equal(back[0].points(), probs[0].points())
    ch = cssdf.ExactChecker(cssdf.load_robot("planar2"))
    for p in back:
        sc = p.scene()
        assert not ch.scene_collision(np.stack([p.start, p.goal]), sc).any()


def test_cssdf_planning_plan_is_the_function_not_a_module():
    import types

    import cssdf.planning

    assert isinstance(cssdf.planning.plan, types.FunctionType) and cssdf.planning.plan is cssdf.plan
