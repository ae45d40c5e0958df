"""CHOMP and STOMP (planning/baselines/) on planar2 around a circle the straight line crosses: the output is
free by the exact checker, keeps its ends and limits, and is timed; the metrics and bad input."""

from pathlib import Path

import numpy as np
import pytest

from cssdf.errors import InvalidInputError, ShapeError
from cssdf.experiments.judge import collision_rate
from cssdf.geometry.checker import ExactChecker
from cssdf.geometry.distance_grid import DistanceGrid
from cssdf.planning.baselines import CHOMPOptions, CostWeights, STOMPOptions, chomp, stomp
from cssdf.planning.baselines.costs import SphereCosts
from cssdf.planning.baselines.trajectory import acceleration_metric, initial_trajectory, velocity_metric
from cssdf.robots.motion import motion_limits
from cssdf.robots.registry import load_robot
from cssdf.scenes.primitives import Circle
from cssdf.scenes.problem import read_problems
from cssdf.scenes.scene import scene_2d

START, GOAL = np.array([0.0, 0.0]), np.array([1.0, 0.0])


@pytest.fixture(scope="module")
def cell():
    """A circle just beyond the straight line's tip: the elbow must bend."""
    robot = load_robot("planar2")
    scene = scene_2d([Circle(6.5 * np.array([np.cos(0.5), np.sin(0.5)]), 0.5)])
    grid = DistanceGrid.from_scene(scene, np.array([[-1.0, -1.0], [7.5, 7.5]]), 0.01)
    return robot, scene, grid


@pytest.fixture(scope="module")
def experiment_problem():
    """The planning experiment's planar2/3 (results/planning_problems_planar2.json): circles on both sides."""
    return read_problems(Path(__file__).parents[3] / "results" / "planning_problems_planar2.json")[3]


# not STOMP on the tip: that case is symmetric in the elbow's sign, and STOMP's weighted noise cancels there
@pytest.mark.parametrize(("solve", "which"), [(chomp, "tip"), (chomp, "experiment"), (stomp, "experiment")])
def test_a_baseline_avoids_what_the_straight_line_hits(cell, experiment_problem, solve, which):
    robot, scene, grid = cell
    start, goal = START, GOAL
    if which == "experiment":
        p = experiment_problem
        scene, start, goal = p.scene, p.start, p.goal
        grid = DistanceGrid.from_scene(scene, np.array([[-7.0, -7.0], [7.0, 7.0]]), 0.01)
    checker = ExactChecker(robot)
    assert collision_rate(checker, np.stack([start, goal]), scene) > 0  # the straight line collides
    r = solve(robot, start, goal, grid)
    assert r.success and r.reason == "" and r.method == solve.__name__
    assert collision_rate(checker, r.waypoints, scene) == 0.0
    assert np.allclose(r.waypoints[0], start) and np.allclose(r.waypoints[-1], goal)
    lim = motion_limits(robot)
    assert (r.waypoints >= lim.lower - 1e-12).all() and (r.waypoints <= lim.upper + 1e-12).all()
    assert r.length > 0.9 * np.linalg.norm(goal - start) and r.duration_s > 0 and (np.diff(r.times) >= 0).all()
    vel = np.diff(r.states, axis=0) / np.maximum(np.diff(r.times), 1e-12)[:, None]
    assert (np.abs(vel) <= lim.velocity * 1.01).all()  # the timing keeps the velocity limits


def test_stomp_is_reproducible_by_its_seed(cell):
    robot, _, grid = cell
    a = stomp(robot, START, GOAL, grid, STOMPOptions(seed=3, iterations=20))
    b = stomp(robot, START, GOAL, grid, STOMPOptions(seed=3, iterations=20))
    assert np.array_equal(a.waypoints, b.waypoints)


def test_an_initial_path_starts_the_optimiser(cell):
    robot, _, grid = cell
    path = np.array([START, [0.5, 0.8], GOAL])
    init = initial_trajectory(START, GOAL, 9, path)  # 10 steps: the corner falls on the sixth state
    steps = np.linalg.norm(np.diff(init, axis=0), axis=1)
    assert np.allclose(init[[0, -1]], [START, GOAL]) and np.allclose(init[5], path[1])
    assert np.allclose(steps, steps[0])  # uniform by arc length
    r = chomp(robot, START, GOAL, grid, CHOMPOptions(iterations=1), initial_path=path)
    assert np.allclose(r.waypoints[1:-1], initial_trajectory(START, GOAL, 64, path)[1:-1], atol=0.11)
    with pytest.raises(InvalidInputError, match="must start at the start"):
        initial_trajectory(START, GOAL, 8, path[::-1])


def test_the_metrics_are_the_difference_operators():
    T = 6
    xi = np.random.default_rng(0).normal(size=T)
    ends = (0.3, -0.2)
    full = np.concatenate([[ends[0]], xi, [ends[1]]])
    b = np.zeros(T)
    b[0], b[-1] = -ends[0], -ends[1]
    assert 0.5 * xi @ velocity_metric(T) @ xi + b @ xi + 0.5 * sum(e * e for e in ends) == pytest.approx(
        0.5 * (np.diff(full) ** 2).sum()
    )
    R = acceleration_metric(T)
    full0 = np.concatenate([[0.0], xi, [0.0]])
    assert xi @ R @ xi == pytest.approx((np.diff(np.concatenate([[0.0], full0, [0.0]]), 2) ** 2).sum())
    line = np.linalg.solve(velocity_metric(T), -b)  # the metric's minimum: the straight line
    assert np.allclose(line, np.linspace(*ends, T + 2)[1:-1])


def test_the_self_term_gradient_is_the_hinge_gradient(cell):
    robot, _, grid = cell
    costs = SphereCosts(robot, grid, CostWeights(self_epsilon=0.5))
    C = costs.centres(np.array([[0.3, 2.6], [0.0, 2.9]]))
    least, cost, grad = costs.self_terms(C)
    assert (cost > 0).all()
    h = 1e-6
    fd = np.zeros_like(C)
    for idx in np.ndindex(C.shape):
        Cp, Cm = C.copy(), C.copy()
        Cp[idx] += h
        Cm[idx] -= h
        fd[idx] = (costs.self_terms(Cp)[1] - costs.self_terms(Cm)[1])[idx[0]] / (2 * h)
    assert np.allclose(grad, fd, atol=1e-5)


def test_the_ends_own_penetration_is_tolerated_and_no_more(cell):
    robot, _, grid = cell
    costs = SphereCosts(robot, grid, CostWeights())
    shallow, deep = np.array([0.5, 0.15]), np.array([0.5, 0.0])  # the tip into the circle: bent, then straight
    D_shallow, _ = costs.clearances(costs.centres(shallow[None]))
    D_deep, _ = costs.clearances(costs.centres(deep[None]))
    assert D_shallow.min() < 0 and D_deep.min() < D_shallow.min()
    assert costs.collides(np.stack([shallow, deep])).all()
    costs.tolerate_ends(shallow, START)
    assert list(costs.collides(np.stack([shallow, deep]))) == [False, True]


def test_a_covariant_chomp_step_descends_the_obstacle_objective(cell):
    """The functional gradient is the continuous functional's, not the discrete sum's (whose central-difference
    speeds add a waypoint-to-waypoint ripple), so the test is CHOMP's own step: ``A^-1 g`` descends."""
    robot, _, grid = cell
    costs = SphereCosts(robot, grid, CostWeights(epsilon=0.1))
    Q = initial_trajectory(np.array([0.0, 0.3]), np.array([1.0, -0.2]), 32)  # the elbow across the circle
    f0, g = costs.functional_gradient(Q)
    assert f0 > 0 and np.abs(g).max() > 0
    step = np.linalg.solve(velocity_metric(32), g)
    for h in (1e-3, 1e-2, 3e-2):
        Qh = Q.copy()
        Qh[1:-1] -= h * step / np.abs(step).max()
        assert costs.functional_gradient(Qh)[0] < f0


def test_far_from_obstacles_chomp_keeps_the_straight_line(cell):
    robot, _, grid = cell
    r = chomp(robot, np.array([-2.0, 0.0]), np.array([-1.5, 0.3]), grid)
    assert r.success and r.iterations == CHOMPOptions().polish_iterations + 1
    assert np.allclose(r.waypoints, initial_trajectory(np.array([-2.0, 0.0]), np.array([-1.5, 0.3]), 64), atol=1e-9)


def test_bad_options_and_ends_are_refused(cell):
    robot, _, grid = cell
    with pytest.raises(InvalidInputError, match="waypoints must be an int >= 1"):
        CHOMPOptions(waypoints=0)
    with pytest.raises(InvalidInputError, match="learning_rate must be a finite number > 0"):
        CHOMPOptions(learning_rate=float("nan"))
    with pytest.raises(InvalidInputError, match="rollouts must be an int >= 2"):
        STOMPOptions(rollouts=1)
    with pytest.raises(InvalidInputError, match=r"noise_decay must be in \(0, 1\]"):
        STOMPOptions(noise_decay=1.5)
    with pytest.raises(ShapeError, match=r"start must be \(2,\)"):
        chomp(robot, np.zeros(3), GOAL, grid)
    with pytest.raises(InvalidInputError, match="goal holds NaN or inf"):
        stomp(robot, START, np.array([np.nan, 0.0]), grid)
    with pytest.raises(InvalidInputError, match="start is outside the joint limits"):
        chomp(robot, np.array([10.0, 0.0]), GOAL, grid)
