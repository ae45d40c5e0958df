"""Scene loading from every shared scene file, primitives' SDF, point clouds, bad files."""

import numpy as np
import pytest

from cssdf.errors import FileFormatError, InvalidInputError, MissingFileError
from cssdf.scenes import Box, Circle, Cylinder, Pose, Rectangle, Scene, Sphere, load_problems, scene_2d

from ..conftest import BENCH, shipped_data

MBM = BENCH / "motion_bench_maker" / "configs"


def _scene_files():
    return sorted((MBM / "scenes").glob("*/scene_*.yaml")) if MBM.exists() else []


@pytest.mark.parametrize("path", _scene_files(), ids=lambda p: p.stem)
def test_every_shared_scene_loads(path):
    scene = Scene.from_yaml(path)
    assert len(scene) > 0 and scene.dim == 3
    pc = scene.point_cloud(0.05)
    assert pc.shape[1] == 3 and len(pc) > 100
    assert scene.sdf(pc).max() < 1e-5  # on some surface (objects may overlap: cans stand in shelves)
    for o in scene.obstacles:
        assert np.abs(o.sdf(o.surface_points(0.05))).max() < 1e-9


def test_problem_files_apply_base_offset():
    prob = shipped_data(MBM / "problems" / "bookshelf_small_panda.yaml")
    raw = Scene.from_yaml(MBM / "scenes" / "bookshelf" / "scene_small.yaml")
    moved = Scene.from_problem(prob)
    shelf_raw = next(o for o in raw.obstacles if o.name == "shelf_bottom")
    shelf = next(o for o in moved.obstacles if o.name == "shelf_bottom")
    assert np.allclose(shelf.pose.position - shelf_raw.pose.position, [0.2, 0.0, -0.7])


def test_every_problem_file_with_a_scene_loads():
    problems = sorted((shipped_data(MBM) / "problems").glob("*.yaml"))
    loaded = 0
    for p in problems:
        try:
            Scene.from_problem(p)
            loaded += 1
        except MissingFileError:  # kitchen and table_bars name scenes that are not shipped
            pass
    assert loaded >= 6


def test_robometrics_problems():
    problems = load_problems(shipped_data(BENCH / "robometrics" / "demo_set.yaml"))
    assert len(problems) == 5
    for pr in problems:
        assert pr.start.shape == (7,) and pr.goals.shape[1] == 7 and len(pr.scene) > 0
    kinds = {type(o) for pr in problems for o in pr.scene.obstacles}
    assert Box in kinds and Cylinder in kinds


def test_wxyz_and_xyzw_agree():
    a = Pose.from_xyzw([0, 0, 0], [0, 0, np.sin(0.4), np.cos(0.4)])
    b = Pose.from_wxyz([0, 0, 0], [np.cos(0.4), 0, 0, np.sin(0.4)])
    assert np.allclose(a.rotation, b.rotation)
    assert np.allclose(a.rotation @ [1, 0, 0], [np.cos(0.8), np.sin(0.8), 0])


def test_primitive_sdfs():
    box = Box(np.array([2.0, 1.0, 0.5]), Pose.from_xyzw([1, 0, 0], [0, 0, 0, 1]))
    assert np.allclose(box.sdf(np.array([[1, 0, 0], [3, 0, 0], [1, 0, 1.25]])), [-0.25, 1.0, 1.0])
    sph = Sphere(0.5, Pose(np.array([0, 0, 1.0])))
    assert np.allclose(sph.sdf(np.array([[0, 0, 0.0]])), [0.5])
    cyl = Cylinder(0.1, 0.4, Pose())
    assert np.allclose(cyl.sdf(np.array([[0.3, 0, 0], [0, 0, 0.5], [0, 0, 0]])), [0.2, 0.3, -0.1])
    rect = Rectangle(np.array([0.0, 0.0]), np.array([2.0, 1.0]), angle=np.pi / 2)
    assert np.allclose(rect.sdf(np.array([[0.0, 1.5], [1.0, 0.0]])), [0.5, 0.5])
    circ = Circle(np.array([1.0, 1.0]), 0.5)
    assert np.allclose(circ.sdf(np.array([[1.0, 1.0]])), [-0.5])


def test_point_cloud_spacing_and_2d():
    s = scene_2d([Circle(np.array([2.0, 0.0]), 0.5), Rectangle(np.array([0.0, 3.0]), np.array([1.0, 0.3]))])
    pc = s.point_cloud(0.05)
    assert pc.shape[1] == 2 and pc.dtype == np.float32
    assert np.abs(s.sdf(pc)).max() < 1e-5
    with pytest.raises(InvalidInputError, match=r"^spacing must be a finite number > 0 \(m\), got 0$"):
        s.point_cloud(0)


def test_bad_scene_files(tmp_path):
    with pytest.raises(MissingFileError, match="scene file not found"):
        Scene.from_yaml(tmp_path / "nope.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("world: [unclosed")
    with pytest.raises(FileFormatError, match="is not valid YAML"):
        Scene.from_yaml(bad)
    bad.write_text("world: {}\n")
    with pytest.raises(FileFormatError, match="expected world.collision_objects"):
        Scene.from_yaml(bad)
    bad.write_text(
        "world:\n  collision_objects:\n    - id: x\n      primitives: [{type: cone, dimensions: [1, 2]}]\n"
        "      primitive_poses: [{position: [0, 0, 0], orientation: [0, 0, 0, 1]}]\n"
    )
    with pytest.raises(FileFormatError, match="object 'x' has unsupported type 'cone'"):
        Scene.from_yaml(bad)
    bad.write_text("set: [{start: [0, 0], goal_ik: [[0, 0, 0]]}]\n")
    with pytest.raises(FileFormatError, match="goal_ik must be a list of 2-joint solutions"):
        load_problems(bad)


def test_mixed_dimension_scene_rejected():
    with pytest.raises(InvalidInputError, match="is 3-D but holds a 2-D Circle"):
        Scene((Circle(np.zeros(2), 1.0),), 3, "mixed")


def test_shipped_benchmarks_by_name_and_bad_names():
    from cssdf.errors import MissingFileError, UnknownBenchmarkError
    from cssdf.scenes.benchmarks import problem_set_names, scene_names

    assert scene_names() == [
        "bookshelf_small",
        "bookshelf_tall",
        "bookshelf_thin",
        "box",
        "cage",
        "table_pick",
        "table_under_pick",
    ]
    assert problem_set_names() == ["robometrics-demo"]
    with pytest.raises(UnknownBenchmarkError, match=r"^unknown benchmark scene 'kitchen'; shipped: bookshelf_small, "):
        Scene.benchmark("kitchen")  # its problem file names a URDF scene that is not shipped
    with pytest.raises(UnknownBenchmarkError, match=r"^unknown problem set 'robometrics'; shipped: robometrics-demo"):
        load_problems("robometrics")
    with pytest.raises(MissingFileError, match=r"^problem file not found: missing\.yaml$"):
        load_problems("missing.yaml")
    for name in scene_names():
        assert len(Scene.benchmark(name)) > 0
