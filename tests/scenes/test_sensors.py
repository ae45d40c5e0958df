"""Simulated depth cameras: returns lie on the surfaces, the strided render keeps what the full one sees,
a view's rays hit the nearest surface, and MotionBenchMaker's sensor rigs give clouds of their scenes."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from cssdf.errors import InvalidInputError
from cssdf.scenes.motion_bench_maker import MBMConfig, sample_scene, sensor_cloud
from cssdf.scenes.primitives import Box, Cylinder, Pose, Sphere
from cssdf.scenes.scene import Scene
from cssdf.scenes.sensors import MBM_CAMERA, look_at


def _scene():
    R = Pose.from_xyzw(np.zeros(3), [0.0, 0.0, 0.38268343, 0.92387953]).rotation  # 45 degrees about z
    return Scene(
        (
            Box(np.array([0.4, 0.3, 0.2]), Pose(np.array([1.5, 0.0, 0.1]), R), "box"),
            Cylinder(0.1, 0.5, Pose(np.array([1.2, 0.6, 0.25])), "can"),
            Sphere(0.15, Pose(np.array([1.2, -0.6, 0.3])), "ball"),
        ),
        3,
        "three",
    )


def test_returns_lie_on_the_nearest_surface():
    scene = _scene()
    cam = look_at(np.array([0.0, 0.0, 1.0]), np.array([1.3, 0.0, 0.2]))
    pts = MBM_CAMERA.render(scene, cam, stride=8)
    assert len(pts) > 100
    assert np.abs(scene.sdf(pts)).max() < 1e-9  # on a surface
    # nothing in front of a return: the segment camera -> return stays outside every obstacle
    for p in pts[:: max(1, len(pts) // 50)]:
        s = cam[:3, 3] + np.linspace(0.0, 0.999, 200)[:, None] * (p - cam[:3, 3])
        assert scene.sdf(s).min() > -1e-9
    assert {o.name for o in scene.obstacles if np.any(np.abs(o.sdf(pts)) < 1e-9)} == {"box", "can", "ball"}


def test_look_at_frames_are_rotations_looking_at_the_target():
    T = look_at(np.array([0.0, 0.0, 1.0]), np.array([1.0, 1.0, 0.0]))
    assert np.allclose(T[:3, :3].T @ T[:3, :3], np.eye(3)) and np.linalg.det(T[:3, :3]) > 0
    assert np.allclose(T[:3, 2], np.array([1.0, 1.0, -1.0]) / np.sqrt(3)) and abs(T[2, 0]) < 1e-12
    with pytest.raises(InvalidInputError, match="own position"):
        look_at(np.zeros(3), np.zeros(3))


def test_a_strided_render_keeps_the_full_renders_voxels():
    scene, objects = sample_scene("bookshelf_small", 0, 3)
    rig = MBMConfig.load("bookshelf_small").sensors
    views = rig.poses(objects)[::3]
    full = np.concatenate([MBM_CAMERA.render(scene, T, 1) for T in views])
    strided = np.concatenate([MBM_CAMERA.render(scene, T, 4) for T in views])
    d, _ = cKDTree(strided).query(full)
    assert np.percentile(d, 99) < 0.012 and d.max() < 0.03  # module doc: 1.1 cm and 2.9 cm measured


def test_mbm_sensor_clouds_are_deterministic_and_on_the_scene():
    a = sensor_cloud("cage", 0, 1)
    b = sensor_cloud("cage", 0, 1)
    assert a.dtype == np.float32 and len(a) > 1000 and np.array_equal(a, b)
    scene, _ = sample_scene("cage", 0, 1)
    assert np.abs(scene.sdf(a)).max() < 1e-5
    c = sensor_cloud("cage", 0, 1, voxel=0.02)
    assert len(c) < len(a) / 2
    assert not np.array_equal(sample_scene("cage", 0, 2)[1]["Cube1"], sample_scene("cage", 0, 1)[1]["Cube1"])
