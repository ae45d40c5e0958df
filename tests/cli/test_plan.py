"""``cssdf plan`` writes a verified trajectory and its figure; bad arguments exit with a one-line error."""

import json

import numpy as np

from cssdf.cli import main


def test_plan_command_planar(tmp_path, capsys):
    cloud = tmp_path / "cloud.npy"
    a = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    np.save(cloud, np.stack([3.0 + 0.6 * np.cos(a), 2.5 + 0.6 * np.sin(a)], 1).astype(np.float32))
    out = tmp_path / "traj.json"
    rc = main(
        [
            "plan",
            "--robot",
            "planar2",
            "--cloud",
            str(cloud),
            "--start",
            "0,0",
            "--goal",
            "1.5,0.3",
            "--method",
            "sampling",
            "--out",
            str(out),
        ]
    )
    assert rc == 0, capsys.readouterr()
    doc = json.loads(out.read_text())
    assert doc["success"] and len(doc["times"]) == len(doc["waypoints"]) and doc["joints"] == ["joint1", "joint2"]
    assert (tmp_path / "traj.png").stat().st_size > 1000
    csv = tmp_path / "traj.csv"
    assert (
        main(
            [
                "plan",
                "--robot",
                "planar2",
                "--start",
                "0,0",
                "--goal",
                "1,0.3",
                "--method",
                "sampling",
                "--out",
                str(csv),
            ]
        )
        == 0
    )
    assert csv.read_text().splitlines()[0] == "t,joint1,joint2"


def test_plan_command_bad_arguments(tmp_path, capsys):
    assert main(["plan", "--robot", "planar2", "--start", "0,x", "--goal", "1,0"]) == 2
    assert "--start must be joint values" in capsys.readouterr().err
    assert (
        main(["plan", "--robot", "planar2", "--cloud", str(tmp_path / "none.npy"), "--start", "0,0", "--goal", "1,0"])
        == 2
    )
    assert "does not exist" in capsys.readouterr().err
    assert main(["plan", "--robot", "planar2", "--start", "0,0"]) == 2
    assert "--goal" in capsys.readouterr().err
