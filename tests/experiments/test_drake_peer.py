"""The Drake peer (experiments/drake_peer.py): its plant is our chain and sphere model, and it plans around
a box; skipped where drake is not installed (the ``peers`` extra)."""

import numpy as np
import pytest
import torch

from cssdf.errors import InvalidInputError
from cssdf.experiments.drake_peer import DrakeKTOOptions, DrakeKTOPeer, _rpy, chain_urdf
from cssdf.experiments.judge import collision_rate
from cssdf.geometry.checker import ExactChecker
from cssdf.robots.registry import load_robot
from cssdf.scenes.primitives import Box, Pose
from cssdf.scenes.scene import Scene

pytest.importorskip("pydrake", reason="drake is not installed: pip install 'drake==1.51.1' (the peers extra)")

START = np.array([-1.2, 0.3, 0.0, -1.8, 0.0, 2.0, 0.785])
GOAL = np.array([1.2, 0.3, 0.0, -1.8, 0.0, 2.0, 0.785])


@pytest.fixture(scope="module")
def panda_peer():
    robot = load_robot("panda")
    scene = Scene((Box(size=np.array([0.1, 0.3, 0.4]), pose=Pose(np.array([0.55, 0.0, 0.45]))),), name="one box")
    return robot, scene, DrakeKTOPeer(robot, scene)


def test_the_plant_is_our_chain_with_our_spheres(panda_peer):
    robot, _, peer = panda_peer
    plant, ctx = peer._plant, peer._plant_context
    inspector = peer._query_port.Eval(ctx).inspector()
    R, t = robot.chain.forward(torch.as_tensor(START[None]))
    plant.SetPositions(ctx, START)
    spheres = np.asarray(robot.spheres(START))
    for j in range(robot.dof):
        X = plant.EvalBodyPoseInWorld(ctx, plant.GetBodyByName(f"b{j + 1}"))
        assert np.allclose(X.rotation().matrix(), R[0, j].numpy(), atol=1e-9)
        assert np.allclose(X.translation(), t[0, j].numpy(), atol=1e-9)
    for s in range(robot.num_spheres):
        gid = next(g for g in inspector.GetAllGeometryIds() if inspector.GetName(g).endswith(f"::s{s}"))
        frame = inspector.GetFrameId(gid)
        body = plant.GetBodyFromFrameId(frame)
        X = plant.EvalBodyPoseInWorld(ctx, body) @ inspector.GetPoseInFrame(gid)
        assert np.allclose(X.translation(), spheres[s, :3], atol=1e-6)
    assert chain_urdf(robot).count("<joint ") == robot.dof


def test_it_plans_around_a_box_and_the_output_is_judged(panda_peer):
    robot, scene, peer = panda_peer
    checker = ExactChecker(robot)
    assert collision_rate(checker, np.stack([START, GOAL]), scene) > 0
    r = peer.plan(START, GOAL)
    assert r.success and r.method == "drake-kto"
    assert np.allclose(r.waypoints[[0, -1]], [START, GOAL]) and r.duration_s > 0
    assert collision_rate(checker, r.waypoints, scene) < 0.02  # constrained at 50 times: it may graze between
    assert min(peer.min_distance(q) for q in r.waypoints[::20]) > -0.01


def test_bad_options_and_robots_are_refused():
    with pytest.raises(InvalidInputError, match="control_points must be an int >= 5"):
        DrakeKTOOptions(control_points=3)
    with pytest.raises(InvalidInputError, match="influence_offset must be a finite number > 0"):
        DrakeKTOOptions(influence_offset=0.0)
    with pytest.raises(InvalidInputError, match="3-D robot"):
        DrakeKTOPeer(load_robot("planar2"), Scene((), dim=2))


def test_urdf_rpy_gives_back_the_rotation_at_gimbal_lock_too():
    from scipy.spatial.transform import Rotation

    rots = list(Rotation.random(20, random_state=0).as_matrix())
    rots += [Rotation.from_euler("xyz", [0.3, s * np.pi / 2, -0.7]).as_matrix() for s in (1, -1)]
    for R in rots:
        r, p, y = _rpy(R)
        assert np.allclose(Rotation.from_euler("xyz", [r, p, y]).as_matrix(), R, atol=1e-9)
