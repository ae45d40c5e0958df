"""The compiled RRTConnect: a path whose every edge the sphere model shows free at the clearance;
seeded; options checked."""

import numpy as np
import pytest

import cssdf
from cssdf.errors import InvalidInputError
from cssdf.planning.rrt import RRTOptions, rrt_connect
from cssdf.planning.sphere_checks import SphereChecks


@pytest.fixture(scope="module")
def planar(planar_problems):
    return cssdf.load_robot("planar2"), planar_problems[:3]


def test_paths_are_free_and_seeded(planar):
    robot, problems = planar
    for p in problems:
        checks = SphereChecks(robot, p.points())
        r = rrt_connect(checks, p.start, p.goal, 2.0, seed=3, options=RRTOptions(clearance=0.01))
        assert r.path is not None and np.allclose(r.path[0], p.start) and np.allclose(r.path[-1], p.goal)
        assert all(checks.motion(a, b, 0.01) for a, b in zip(r.path[:-1], r.path[1:]))
        again = rrt_connect(checks, p.start, p.goal, 2.0, seed=3, options=RRTOptions(clearance=0.01))
        assert np.array_equal(again.path, r.path)


def test_an_unreachable_goal_ends_at_the_time_limit(planar):
    robot, _ = planar
    # a circle whose near edge the first link touches at q0 = 0.59 rad for every q1: start and goal on
    # either side of that cut
    circle = np.array([[3.0 + 0.6 * np.cos(a), 2.0 + 0.6 * np.sin(a)] for a in np.linspace(0, 2 * np.pi, 200)])
    checks = SphereChecks(robot, circle)
    start, goal = np.array([-1.0, 0.5]), np.array([1.0, 0.2])
    assert checks.states(np.stack([start, goal]), 0.0).all()
    r = rrt_connect(checks, start, goal, 0.3, seed=0)
    assert r.path is None and 0.25 < r.seconds < 1.5


def test_options_are_checked():
    for bad in ({"range": 0.0}, {"clearance": -1.0}, {"max_nodes": 1}, {"shortcuts": 1.5}, {"range": float("nan")}):
        with pytest.raises(InvalidInputError):
            RRTOptions(**bad)
