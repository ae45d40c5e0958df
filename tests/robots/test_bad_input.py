"""Every bad input gets a typed error with an exact message."""

import numpy as np
import pytest
import torch

import cssdf
from cssdf.errors import (
    CssdfError,
    DofMismatchError,
    FileFormatError,
    InvalidInputError,
    MissingFileError,
    NonFiniteInputError,
    PointDimensionError,
    RobotModelError,
    ShapeError,
    UnknownRobotError,
)
from cssdf.geometry.checker import ExactChecker
from cssdf.robots.urdf import example_robot_data_dir

PANDA_DIR = example_robot_data_dir() / "example-robot-data" / "robots" / "panda_description"


def test_unknown_robot_lists_valid_names():
    with pytest.raises(UnknownRobotError) as e:
        cssdf.load_robot("pandaa")
    assert (
        str(e.value) == "unknown robot 'pandaa': valid names are panda, planar2, ur5, "
        "or a path to a .urdf file or a robot bundle folder"
    )
    assert isinstance(e.value, KeyError) and isinstance(e.value, CssdfError)


def test_nan_and_inf(planar):
    with pytest.raises(NonFiniteInputError, match=r"^q contains NaN or inf$"):
        planar.spheres(np.array([0.0, np.nan]))
    with pytest.raises(NonFiniteInputError, match=r"^q contains NaN or inf$"):
        planar.self_collision(torch.tensor([[np.inf, 0.0]]))


def test_wrong_dof_and_shape(panda, planar):
    with pytest.raises(DofMismatchError, match=r"^q has 3 joints, the robot has 2$"):
        planar.spheres(np.zeros(3))
    with pytest.raises(ShapeError, match=r"^q must have shape \(dof,\) or \(B, dof\), got \(2, 2, 7\)$"):
        panda.spheres(np.zeros((2, 2, 7)))
    with pytest.raises(InvalidInputError, match=r"^q must be an array of real numbers, got dtype <U1$"):
        planar.spheres(np.array(["a", "b"]))


def test_complex_and_boolean_q_are_rejected(planar):
    with pytest.raises(InvalidInputError, match=r"^q must be an array of real numbers, got dtype complex128$"):
        planar.spheres(np.array([0.1 + 1j, 0.2]))
    with pytest.raises(InvalidInputError, match=r"^q must be an array of real numbers, got dtype bool$"):
        planar.self_collision(np.array([True, False]))
    with pytest.raises(InvalidInputError, match=r"^q must be an array of real numbers, got dtype torch.complex64$"):
        planar.spheres(torch.zeros(2, dtype=torch.complex64))
    with pytest.raises(InvalidInputError, match=r"^q must be an array of real numbers, got dtype torch.bool$"):
        planar.spheres(torch.zeros(2, dtype=torch.bool))


def test_wrong_point_dimension(planar):
    ck = ExactChecker(planar)
    with pytest.raises(PointDimensionError, match=r"^points are 3-D, the robot's workspace is 2-D$"):
        ck.points_collision(np.zeros(2), np.zeros((4, 3)))
    with pytest.raises(NonFiniteInputError, match=r"^points contains NaN or inf$"):
        ck.points_collision(np.zeros(2), np.array([[np.nan, 0.0]]))


def test_outside_limits_is_allowed_but_reported(panda):
    q = torch.zeros(7)  # joint 4's upper limit is -0.0698
    assert panda.spheres(q).shape == (panda.num_spheres, 4)
    assert panda.within_limits(q).item() is False


def test_missing_urdf(tmp_path):
    with pytest.raises(MissingFileError, match=r"^URDF file not found: .*nope\.urdf$"):
        cssdf.load_robot(str(tmp_path / "nope.urdf"))


def test_malformed_urdf(tmp_path):
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot><link name=")
    with pytest.raises(FileFormatError, match=r"could not be parsed"):
        cssdf.load_robot(str(bad), spheres=PANDA_DIR / "nothing.yaml")


def test_missing_mesh(tmp_path):
    text = (PANDA_DIR / "urdf" / "panda.urdf").read_text().replace("collision/link3.stl", "collision/gone.stl")
    urdf = tmp_path / "panda.urdf"
    urdf.write_text(text)
    with pytest.raises(MissingFileError, match=r"collision/gone\.stl could not be found"):
        cssdf.load_robot(str(urdf))


def test_sphere_file_errors(tmp_path):
    f = tmp_path / "s.yaml"
    with pytest.raises(MissingFileError, match=r"^sphere file not found: "):
        cssdf.load_robot("panda", spheres=f)
    f.write_text("collision_spheres: [1, 2")
    with pytest.raises(FileFormatError, match=r"is not valid YAML"):
        cssdf.load_robot("panda", spheres=f)
    f.write_text("collision_spheres:\n  panda_link1:\n    - {center: [0, 0], radius: 0.1}\n")
    with pytest.raises(FileFormatError, match=r"link 'panda_link1' sphere 0 needs a finite 3-D center and radius"):
        cssdf.load_robot("panda", spheres=f)
    f.write_text("collision_spheres:\n  wrist_9:\n    - {center: [0, 0, 0], radius: 0.1}\n")
    with pytest.raises(RobotModelError, match=r"^sphere file names link 'wrist_9' that robot 'panda' does not have$"):
        cssdf.load_robot("panda", spheres=f)


def test_missing_srdf(tmp_path):
    with pytest.raises(MissingFileError, match=r"^SRDF file not found: "):
        cssdf.load_robot("panda", srdf=tmp_path / "x.srdf")


def test_planar_takes_no_files():
    with pytest.raises(RobotModelError, match=r"^robot 'planar2' is analytic: it takes no SRDF or sphere file$"):
        cssdf.load_robot("planar2", spheres="x.yaml")


def test_cli_reports_errors(capsys):
    from cssdf.cli import main

    assert main(["info", "nobot"]) == 2
    assert "cssdf: error: unknown robot 'nobot'" in capsys.readouterr().err
    assert main(["info", "planar2"]) == 0
    assert "robot planar2: 2 joints" in capsys.readouterr().out


def test_urdf_without_a_sphere_file_says_how_to_make_one():
    with pytest.raises(
        MissingFileError,
        match=r"robot 'panda' has no sphere file: fit one with "
        r"`cssdf spherize .*panda\.urdf --out panda_spheres\.yaml`",
    ):
        cssdf.load_robot(str(PANDA_DIR / "urdf" / "panda.urdf"))
