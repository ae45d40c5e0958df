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


def test_plan_to_a_goal_pose_and_from_a_problems_pose(tmp_path, capsys):
    import cssdf

    p = cssdf.load_problems("robometrics-demo")[2]
    pose, frame = p.pose_goal()
    from scipy.spatial.transform import Rotation

    xyzw = Rotation.from_matrix(pose.rotation).as_quat()
    out = tmp_path / "pose.json"
    start = ",".join(str(v) for v in p.start)
    args = ["plan", "--problem", "robometrics-demo", "--index", "2", "--method", "sampling", "--out", str(out)]
    assert main(args + ["--from-pose"]) == 0, capsys.readouterr()
    doc = json.loads(out.read_text())
    assert doc["success"] and doc["info"]["ik"]["frame"] == frame
    goal_pose = [str(v) for v in [*pose.position, *xyzw]]
    rc = main(["plan", "--benchmark", "bookshelf_small", "--start", start, "--goal-pose", *goal_pose,
               "--goal-frame", frame, "--method", "sampling", "--out", str(out)])  # fmt: skip
    assert rc in (0, 1), capsys.readouterr()  # a plan or a reason: the pose was read and solved
    assert main(["plan", "--start", start, "--goal", start, "--goal-pose", *goal_pose, "--out", str(out)]) == 2
    assert "one of --goal and --goal-pose" in capsys.readouterr().err
    assert main(["plan", "--start", start, "--from-pose", "--out", str(out)]) == 2
    assert "--from-pose plans to a problem's goal pose" in capsys.readouterr().err
    bad = ["plan", "--start", start, "--goal-pose", "0.4", "0", "0.5", "0", "0", "0", "3", "--out", str(out)]
    assert main(bad) == 2 and "norm" in capsys.readouterr().err


def test_problems_make_motionbenchmaker(tmp_path, capsys):
    out = tmp_path / "cage.json"
    rc = main(["problems", "make", "motionbenchmaker", "--scene", "cage", "--samples", "2", "--out", str(out)])
    assert rc == 0, capsys.readouterr()
    from cssdf.scenes import read_problems

    ps = read_problems(out)
    assert len(ps) == 2 and ps[0].group == "cage" and len(ps[0].points()) > 1000
    rc = main(["problems", "make", "motionbenchmaker", "--scene", "kitchen", "--out", str(out)])
    assert rc == 2 and "shipped: bookshelf_small" in capsys.readouterr().err
