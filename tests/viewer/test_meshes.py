"""The viewer's robot geometry: each URDF collision object posed where pinocchio puts it; planar2's spheres."""

import numpy as np
import pytest

pytest.importorskip("viser")

from cssdf.viewer.meshes import mesh_poses, robot_meshes  # noqa: E402


@pytest.mark.parametrize("seed", [0, 1])
def test_panda_meshes_sit_where_pinocchio_places_its_geometry(panda, seed):
    import pinocchio as pin

    meshes = robot_meshes(panda)
    um = panda.urdf_model
    assert [m.name for m in meshes] == [g.name for g in um.geom.geometryObjects]
    q = panda.sample_configurations(1, __import__("torch").Generator().manual_seed(seed))[0].double().numpy()
    data, gdata = um.model.createData(), um.geom.createData()
    pin.forwardKinematics(um.model, data, q)
    pin.updateGeometryPlacements(um.model, data, um.geom, gdata)
    T = mesh_poses(panda, meshes, q)
    for k, placement in enumerate(gdata.oMg):
        np.testing.assert_allclose(T[k], placement.homogeneous, atol=1e-9)
    assert all(len(m.faces) > 0 and m.vertices.dtype == np.float32 for m in meshes)


def test_planar2_is_drawn_as_its_spheres(planar):
    meshes = robot_meshes(planar)
    q = np.array([0.4, -1.1])
    T = mesh_poses(planar, meshes, q)
    s = np.asarray(planar.spheres(q))
    np.testing.assert_allclose(T[:, :2, 3], s[:, :2], atol=1e-6)
    radii = [float(np.linalg.norm(m.vertices, axis=1).max()) for m in meshes]
    np.testing.assert_allclose(radii, s[:, 2], rtol=1e-5)
