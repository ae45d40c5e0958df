"""The compiled IK kernels: the frame Jacobian against finite differences of the frame's pose, and the
solver's answers against the robot's own forward kinematics."""

import numpy as np
import pytest

from cssdf.planning.ik import _kernels
from cssdf.robots.kinematic_arrays import KinematicArrays


def _pose(robot, q, frame):
    return robot.frame_pose(q, frame)


@pytest.mark.parametrize("name,frame", [("panda", "panda_hand_tcp"), ("panda", "panda_link4"), ("planar2", "tip")])
def test_frame_jacobian_matches_finite_differences(request, name, frame):
    robot = request.getfixturevalue("panda" if name == "panda" else "planar")
    kin = KinematicArrays.from_robot(robot, np.float64)
    f = robot.frames[frame]
    rng = np.random.default_rng(0)
    lo, hi = robot.lower.double().numpy(), robot.upper.double().numpy()
    for _ in range(5):
        q = lo + rng.random(robot.dof) * (hi - lo)
        jac, pose = np.empty((6, robot.dof)), np.empty((4, 4))
        _kernels.frame_jacobian(q, kin, f.body, f.placement, 0.5, jac, pose)
        assert np.allclose(pose, _pose(robot, q, frame), atol=1e-12)
        h = 1e-6
        for j in range(robot.dof):
            dq = np.zeros(robot.dof)
            dq[j] = h
            Tp, Tm = _pose(robot, q + dq, frame), _pose(robot, q - dq, frame)
            dp = (Tp[:3, 3] - Tm[:3, 3]) / (2 * h)
            dR = (Tp[:3, :3] - Tm[:3, :3]) / (2 * h) @ pose[:3, :3].T  # skew(omega)
            omega = np.array([dR[2, 1], dR[0, 2], dR[1, 0]])
            assert np.allclose(jac[:3, j], dp, atol=1e-6)
            assert np.allclose(jac[3:, j], 0.5 * omega, atol=1e-6)


def test_solver_reaches_poses_of_random_configurations(panda):
    kin = KinematicArrays.from_robot(panda, np.float64)
    f = panda.frames[panda.tool_frame]
    rng = np.random.default_rng(1)
    lo, hi = panda.lower.double().numpy(), panda.upper.double().numpy()
    reached = 0
    for _ in range(20):
        T = panda.frame_pose(lo + rng.random(7) * (hi - lo))
        seeds = lo + rng.random((32, 7)) * (hi - lo)
        q, err, its = np.empty((32, 7)), np.empty((32, 2)), np.empty(32, np.int64)
        n = _kernels.solve_seeds(seeds, kin, f.body, f.placement, T[:3, :3].copy(), T[:3, 3].copy(), 0.2, lo, hi,
                                 100, 1e-4, 1e-3, 1, q, err, its)  # fmt: skip
        ok = (err[:n, 0] <= 1e-4) & (err[:n, 1] <= 1e-3)
        assert np.all(its[n:] == -1) and np.all(q[:n] >= lo) and np.all(q[:n] <= hi)
        if ok.any():
            reached += 1
            got = panda.frame_pose(q[:n][ok][0])
            assert np.abs(got[:3, 3] - T[:3, 3]).max() <= 1e-4
            angle = np.arccos(np.clip((np.trace(got[:3, :3].T @ T[:3, :3]) - 1) / 2, -1, 1))
            assert angle <= 1e-3 + 1e-9
            assert abs(angle - err[:n][ok][0, 1]) < 1e-6  # the reported error is the true one
    assert reached == 20


def test_rotation_error_near_pi_is_the_rotation_vector():
    """The rotation vector of a rotation by pi - 1e-6 about a tilted axis (the branch that reads the axis
    from the symmetric part)."""
    axis = np.array([1.0, -2.0, 0.5]) / np.linalg.norm([1.0, -2.0, 0.5])
    for angle in (np.pi - 1e-6, np.pi - 1e-3, 1.0, 1e-8):
        K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        R = np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K
        out = np.empty(3)
        got = _kernels._rotation_error(R, np.eye(3), out)
        assert abs(got - angle) < 1e-7
        assert np.allclose(out, angle * axis, atol=1e-6)
