"""Robot bundles (robots/bundle.py): a URDF robot saved beside a field loads again from the folder alone."""

import shutil
from pathlib import Path

import pytest

import cssdf
from cssdf.errors import FileFormatError, MissingFileError, RobotModelError
from cssdf.robots.bundle import BUNDLE, is_bundle, load_bundle, write_bundle

HERE = Path(__file__).parents[1] / "build"
URDF, SPHERES = HERE / "two_link.urdf", HERE / "two_link.spheres.yaml"


@pytest.fixture()
def bundle(tmp_path):
    robot = cssdf.load_robot(str(URDF), spheres=SPHERES)
    write_bundle(tmp_path / "b", robot)
    return tmp_path / "b", robot


def test_bundle_round_trip(bundle):
    folder, robot = bundle
    assert is_bundle(folder) and is_bundle(folder / BUNDLE)
    again = cssdf.load_robot(str(folder))
    assert again.name == robot.name == "two_link" and again.dof == 2
    assert again.description.spheres_sha256 == robot.description.spheres_sha256
    assert (again.sphere_radius == robot.sphere_radius).all()


def test_example_robot_data_paths_are_stored_relative(tmp_path):
    robot = cssdf.load_robot("ur5")
    write_bundle(tmp_path, robot)
    doc = (tmp_path / BUNDLE).read_text()
    assert '"urdf": "erd:example-robot-data/robots/ur_description/urdf/ur5_robot.urdf"' in doc
    assert load_bundle(tmp_path).description.spheres_sha256 == robot.description.spheres_sha256


def test_bundle_refusals(bundle, tmp_path):
    folder, _ = bundle
    with pytest.raises(RobotModelError, match="is a robot bundle: its SRDF and sphere file are fixed"):
        cssdf.load_robot(str(folder), spheres=SPHERES)
    edited = tmp_path / "edited"
    shutil.copytree(folder, edited)
    with open(edited / "spheres.yaml", "a") as f:
        f.write("# touched\n")
    with pytest.raises(FileFormatError, match="differs from the one recorded"):
        load_bundle(edited)
    (edited / "spheres.yaml").unlink()
    with pytest.raises(MissingFileError, match="sphere file .* not found"):
        load_bundle(edited)
    (edited / BUNDLE).write_text("{not json")
    with pytest.raises(FileFormatError, match="is not valid JSON"):
        load_bundle(edited)
    with pytest.raises(MissingFileError, match="no robot bundle"):
        load_bundle(tmp_path / "nothing")
    with pytest.raises(RobotModelError, match="has no URDF or sphere file to bundle"):
        write_bundle(tmp_path / "p", cssdf.load_robot("planar2"))
