"""The trajectory file cssdf plan writes and cssdf view reads: round trip, and a typed error for every bad file."""

import json

import numpy as np
import pytest

import cssdf
from cssdf.errors import FileFormatError, MissingFileError, RobotMismatchError
from cssdf.planning.result import PlanResult
from cssdf.planning.trajectory_file import read_trajectory, trajectory_of, write_trajectory


def _result(dof: int) -> PlanResult:
    w = np.linspace(np.zeros(dof), np.full(dof, 0.3), 5)
    info = {"verification": {"ok": True, "reason": ""}, "candidates": [w]}
    return PlanResult(True, w, np.linspace(0.0, 1.2, 5), 0.05, "sampling", info)


def test_round_trip_keeps_times_waypoints_verification_and_obstacles(tmp_path, planar):
    r = _result(2)
    path = write_trajectory(tmp_path / "t.json", planar, r, {"benchmark": "x", "spacing": 0.03})
    t = read_trajectory(path, planar)
    np.testing.assert_array_equal(t.waypoints, r.waypoints)
    np.testing.assert_array_equal(t.times, r.times)
    assert (t.robot, t.method, t.success, t.verified) == ("planar2", "sampling", True, True)
    assert t.obstacles == {"benchmark": "x", "spacing": 0.03}
    assert "candidates" not in json.loads(path.read_text())["info"]
    assert trajectory_of(planar, r).verified is True


def test_a_file_for_another_robot_names_both(tmp_path, planar, panda):
    path = write_trajectory(tmp_path / "t.json", planar, _result(2))
    with pytest.raises(RobotMismatchError, match=r"robot 'planar2' \(2 joints\), not for 'panda' \(7 joints\)"):
        read_trajectory(path, panda)


@pytest.mark.parametrize(
    "text, message",
    [
        ("not json", "not a JSON trajectory file"),
        ('{"robot": "planar2"}', "needs times, waypoints"),
        ('{"robot": "planar2", "times": [0, 1], "waypoints": [[0, 0]]}', "K = len"),
        ('{"robot": "planar2", "times": [0, 1], "waypoints": [[0, 0], [NaN, 0]]}', "NaN or inf"),
        ('{"robot": "planar2", "times": [0], "waypoints": [["a", 0]]}', "must be numbers"),
    ],
)
def test_a_bad_file_is_a_format_error(tmp_path, text, message):
    path = tmp_path / "t.json"
    path.write_text(text)
    with pytest.raises(FileFormatError, match=message):
        read_trajectory(path)


def test_a_missing_file(tmp_path):
    with pytest.raises(MissingFileError, match="does not exist"):
        read_trajectory(tmp_path / "none.json")


def test_cssdf_plan_records_the_obstacles_it_was_given(tmp_path):
    from cssdf.cli import main

    out = tmp_path / "t.json"
    args = ["plan", "--robot", "planar2", "--start", "0,0", "--goal", "0.5,0.5", "--method", "sampling"]
    assert main([*args, "--out", str(out)]) == 0
    t = read_trajectory(out, cssdf.load_robot("planar2"))
    assert t.obstacles == {} and t.verified is True and np.allclose(t.waypoints[-1], [0.5, 0.5])


def test_cssdf_plan_records_a_cloud_file_by_absolute_path(tmp_path, monkeypatch):
    from cssdf.cli import main

    np.save(tmp_path / "cloud.npy", np.array([[4.0, 4.0]], np.float32))
    monkeypatch.chdir(tmp_path)
    args = ["plan", "--robot", "planar2", "--cloud", "cloud.npy", "--start", "0,0", "--goal", "0.5,0.5"]
    assert main([*args, "--method", "sampling", "--out", "t.json"]) == 0
    t = read_trajectory(tmp_path / "t.json")
    assert t.obstacles["cloud"] == str((tmp_path / "cloud.npy").resolve()) and t.obstacles["spacing"] == 0.03
