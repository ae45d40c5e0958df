"""Any URDF loads the same way: a UR5 from example-robot-data, with spheres fitted on the fly."""

import numpy as np
import pinocchio as pin
import pytest

import cssdf
from cssdf.robots.urdf import example_robot_data_dir

UR5 = example_robot_data_dir() / "example-robot-data" / "robots" / "ur_description" / "urdf" / "ur5_robot.urdf"


@pytest.fixture(scope="module")
def ur5(tmp_path_factory):
    from cssdf.geometry.spherize import SphereFitConfig, fit_link_spheres
    from cssdf.robots.sphere_file import write_spheres
    from cssdf.robots.urdf import load_urdf_model

    res = fit_link_spheres(
        load_urdf_model(UR5), SphereFitConfig(budget=14, max_per_link=3, fit_samples=600, iterations=5)
    )
    path = tmp_path_factory.mktemp("ur5") / "ur5.spheres.yaml"
    write_spheres(path, res.spheres, robot="ur5")
    srdf = UR5.parent.parent / "srdf" / "ur5.srdf"
    return cssdf.load_robot(str(UR5), srdf=srdf, spheres=path)


def test_ur5_loads(ur5):
    assert ur5.dof == 6 and ur5.workspace_dim == 3
    assert ur5.joint_names[0] == "shoulder_pan_joint"
    assert ur5.self_collision_pairs.shape[0] > 0


def test_ur5_fk_matches_pinocchio(ur5):
    um = ur5.urdf_model
    data = um.model.createData()
    rng = np.random.default_rng(0)
    q = rng.uniform(-np.pi, np.pi, (16, 6))
    ours = ur5.spheres(q)[..., :3]
    for b, qi in enumerate(q):
        pin.forwardKinematics(um.model, data, qi)
        for s, body in enumerate(ur5.sphere_body.tolist()):
            M = data.oMi[body + 1]
            assert np.abs(ours[b, s] - (M.rotation @ ur5.sphere_local[s] + M.translation)).max() < 1e-9
