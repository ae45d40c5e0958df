"""``Problem``, the one problem type: its checks, and both files it is read from give the same problem."""

import json

import numpy as np
import pytest

import cssdf
from cssdf.errors import FileFormatError, InvalidInputError, NonFiniteInputError, ShapeError
from cssdf.scenes import Circle, Problem, load_problems, read_problems, scene_2d, write_problems


def test_a_robometrics_problem_round_trips_through_a_problem_file(tmp_path):
    problems = load_problems("robometrics-demo")
    assert cssdf.Problem is Problem and [p.source for p in problems[:2]] == [
        {"robometrics": "robometrics-demo", "index": 0},
        {"robometrics": "robometrics-demo", "index": 1},
    ]
    p = problems[3]
    assert p.robot == "panda" and p.group == "robometrics" and p.goals.shape == (len(p.goals), 7)
    assert np.array_equal(p.goal, p.goals[0]) and p.goal_pose
    write_problems(problems, tmp_path / "p.json")
    back = read_problems(tmp_path / "p.json")
    assert [b.name for b in back] == [q.name for q in problems]
    assert all(np.array_equal(b.goals, q.goals) and np.array_equal(b.start, q.start) for b, q in zip(back, problems))
    assert np.array_equal(back[3].points(), p.points())  # the same scene rebuilt: the same cloud
    assert back[3].goal_pose == p.goal_pose and back[3].source == p.source
    doc = json.loads((tmp_path / "p.json").read_text())  # a file naming one "goal" (the earlier form) reads too
    for d in doc["problems"]:
        d["goal"] = d.pop("goals")[0]
    (tmp_path / "one.json").write_text(json.dumps(doc))
    assert all(np.array_equal(b.goals, q.goals[:1]) for b, q in zip(read_problems(tmp_path / "one.json"), problems))


def test_a_problem_from_its_source_is_the_one_read_back(tmp_path):
    circles = [[3.0, 1.0, 0.5], [-2.0, 4.0, 0.8]]
    p = Problem.from_source("c/0", "planar2", [0.1, 0.2], [[1.0, -1.0], [0.5, 0.5]], {"circles": circles}, 0.1)
    assert p.group == "circles" and len(p.scene) == 2 and p.goals.shape == (2, 2)
    write_problems([p], tmp_path / "p.json")
    (b,) = read_problems(tmp_path / "p.json")
    assert np.array_equal(b.points(), p.points()) and np.array_equal(b.goals, p.goals) and b.spacing == 0.1
    single = Problem("one", "planar2", [0.0, 0.0], [1.0, 1.0], p.scene)
    assert single.goals.shape == (1, 2)  # one goal given as (dof,)


def test_bad_problems():
    scene = scene_2d([Circle(np.zeros(2), 1.0)])
    with pytest.raises(ShapeError, match="start must be \\(dof,\\) and goals \\(K, dof\\)"):
        Problem("x", "planar2", [0.0, 0.0], [[0.0, 0.0, 0.0]], scene)
    with pytest.raises(ShapeError, match="with K >= 1"):
        Problem("x", "planar2", [0.0, 0.0], np.zeros((0, 2)), scene)
    with pytest.raises(NonFiniteInputError, match="problem x: start and goals must be finite"):
        Problem("x", "planar2", [0.0, np.nan], [0.0, 0.0], scene)
    with pytest.raises(InvalidInputError, match="spacing must be a number > 0"):
        Problem("x", "planar2", [0.0, 0.0], [0.0, 0.0], scene, spacing=0.0)
    with pytest.raises(InvalidInputError, match="has no source to rebuild its scene from"):
        Problem("x", "planar2", [0.0, 0.0], [0.0, 0.0], scene).to_json()


def test_bad_problem_files(tmp_path):
    bad = tmp_path / "bad.json"
    with pytest.raises(FileNotFoundError):
        read_problems(bad)
    bad.write_text("{not json")
    with pytest.raises(FileFormatError, match="not a cssdf problem file"):
        read_problems(bad)
    bad.write_text(json.dumps({"problems": [{"name": "a", "robot": "planar2", "scene": {"circles": []}}]}))
    with pytest.raises(FileFormatError, match="not a cssdf problem file"):
        read_problems(bad)
    row = {"name": "a", "robot": "planar2", "scene": {"cones": []}, "start": [0, 0], "goals": [[0, 0]], "spacing": 1}
    bad.write_text(json.dumps({"problems": [row]}))
    with pytest.raises(FileFormatError, match="problem a has an unknown scene"):
        read_problems(bad)
    row["scene"], row["start"] = {"circles": []}, [0, float("nan")]
    bad.write_text(json.dumps({"problems": [row]}))
    with pytest.raises(FileFormatError, match="start and goals must be finite"):
        read_problems(bad)
