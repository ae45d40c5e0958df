"""Named frames: every frame of the URDF model, the tool frame of each robot, poses against pinocchio."""

import numpy as np
import pinocchio as pin
import pytest

import cssdf
from cssdf.errors import InvalidInputError


def test_frames_match_pinocchio(panda):
    m = panda.urdf_model.model
    d = m.createData()
    q = panda.sample_configurations(4).double().numpy()
    for name in ("panda_hand_tcp", "panda_link8", "panda_leftfinger", "panda_link0", "panda_joint4"):
        T = panda.frame_pose(q, name)
        for qi, Ti in zip(q, T):
            pin.framesForwardKinematics(m, d, qi)
            assert np.allclose(d.oMf[m.getFrameId(name)].homogeneous, Ti, atol=1e-12)


def test_tool_frames_and_summary(panda, planar):
    assert panda.tool_frame == "panda_hand_tcp" and cssdf.load_robot("ur5").tool_frame == "tool0"
    assert planar.tool_frame == "tip" and np.allclose(planar.frame_pose(np.zeros(2))[:3, 3], [6.0, 0.0, 0.0])
    assert "tool frame panda_hand_tcp" in panda.summary() and "panda_link8" in panda.summary()
    with pytest.raises(InvalidInputError, match="no frame 'gripper'; valid frames: .*panda_hand_tcp"):
        panda.frame_pose(np.zeros(7), "gripper")
