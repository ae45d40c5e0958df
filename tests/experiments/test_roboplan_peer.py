"""The roboplan peer (experiments/roboplan_peer.py) on robometrics problem 0: its paths are free by cssdf's
exact checker with the obstacles as roboplan primitives and as an octree of the scene's surface cloud."""

import numpy as np
import pytest

pytest.importorskip("roboplan")
pytest.importorskip("roboplan.rrt")
pytest.importorskip("roboplan.toppra")

from cssdf.experiments.roboplan_peer import RoboplanOptions, RoboplanPeer  # noqa: E402
from cssdf.robots.motion import densify, motion_limits  # noqa: E402

CLOUD_SPACING = 0.03
# edges checked at the step the paths are judged at (roboplan's examples use 0.05 rad: a shortcut can then
# graze an obstacle by ~0.1 mm between two of its checks, which densify(path, 0.01) sees)
OPTIONS = RoboplanOptions(collision_check_step_size=0.01, octree_resolution=CLOUD_SPACING, seed=0)


@pytest.fixture(scope="module")
def problem(demo_problems):
    return demo_problems[0]


@pytest.fixture(scope="module")
def peers(problem):
    return {
        "primitives": RoboplanPeer.panda(problem.scene, OPTIONS),
        "octree": RoboplanPeer.panda(problem.scene.point_cloud(CLOUD_SPACING), OPTIONS),
    }


@pytest.fixture(scope="module")
def goal(problem, peers, panda_checker):
    """The first of the problem's goal IK solutions free for cssdf's checker and for both peers (the octree's
    voxels reach up to a voxel beyond the obstacles: some goals touch them)."""
    assert not panda_checker.scene_collision(problem.start[None], problem.scene)[0]
    assert not panda_checker.self_collision(problem.start[None])[0]
    exact = panda_checker.scene_collision(problem.goals, problem.scene) | panda_checker.self_collision(problem.goals)
    for g, hit in zip(problem.goals, exact):
        if not hit and not any(p.collides(g) or p.collides(problem.start) for p in peers.values()):
            return g
    pytest.fail("no goal of robometrics problem 0 is free for both peers")


@pytest.fixture(scope="module", params=["primitives", "octree"])
def peer(request, peers):
    return peers[request.param]


def _free(checker, q, scene):
    return not (checker.scene_collision(q, scene) | checker.self_collision(q)).any()


def test_peer_path_is_free_and_its_trajectory_within_limits(peer, problem, goal, panda, panda_checker):
    start = problem.start
    r = peer.plan(start, goal)
    assert r.success, r.reason
    assert r.path.shape[1] == 7 and np.allclose(r.path[0], start) and np.allclose(r.path[-1], goal)
    states, _ = densify(r.path, 0.01)
    assert _free(panda_checker, states, problem.scene)

    q, t = r.trajectory_q, r.trajectory_t
    assert q.shape == (len(t), 7) and len(t) > 2
    assert np.allclose(q[0], start) and np.allclose(q[-1], goal)
    assert t[0] == 0 and np.all(np.diff(t) > 0) and r.duration_s == pytest.approx(t[-1])
    lim = motion_limits(panda)
    assert np.all(q >= lim.lower - 1e-9) and np.all(q <= lim.upper + 1e-9)
    v = np.abs(np.diff(q, axis=0)) / np.diff(t)[:, None]
    assert np.all(v <= lim.velocity * 1.01)  # mean speed over every sample step within the limits
    assert _free(panda_checker, q, problem.scene)  # Hermite TOPP-RA stays on the path's segments


def test_peer_times_planning_apart_from_building(peer, problem, goal):
    r = peer.plan(problem.start, goal)
    assert r.success, r.reason
    assert r.planning_time_s > 0 and r.rrt_time_s > 0 and r.shortcut_time_s > 0 and r.toppra_time_s > 0
    assert r.planning_time_s >= r.rrt_time_s + r.shortcut_time_s + r.toppra_time_s
    assert r.build_time_s > 0 and r.build_time_s == peer.build_time_s
    assert r.tree_nodes >= 2


def test_peer_scene_agrees_with_the_exact_checker(problem, peers, panda_checker):
    """Same frame, same pairs: roboplan's primitives scene says what cssdf's checker says on random
    configurations (roboplan checks the meshes, cssdf their hulls: a rare hull-only touch may differ)."""
    peer = peers["primitives"]
    lim = motion_limits(panda_checker.robot)
    q = lim.lower + np.random.default_rng(0).random((100, 7)) * (lim.upper - lim.lower)
    exact = panda_checker.scene_collision(q, problem.scene) | panda_checker.self_collision(q)
    ours = np.array([peer.collides(x) for x in q])
    assert exact.any() and (~exact).any()
    assert (ours == exact).mean() >= 0.95
    assert not (ours & ~exact).any()  # the meshes lie inside the hulls
