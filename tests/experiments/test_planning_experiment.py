"""``cssdf experiment planning`` on two planar problems: tables written, resumed without redoing work."""

import json

from cssdf.experiments.planning import PlanningExperimentConfig, run_planning_experiment


def test_planning_experiment_writes_tables_and_resumes(tmp_path):
    cfg = PlanningExperimentConfig(robot="planar2", problems=1, compare=(), out=str(tmp_path), time_limit=2.0)
    md = run_planning_experiment(cfg)
    text = md.read_text()
    assert "| safe-opt |" in text and "solvable" in text
    log = tmp_path / "planning_planar2.jsonl"
    rows = [json.loads(x) for x in log.read_text().splitlines()]
    assert {r["method"] for r in rows} >= {"sampling", "sampling+opt", "safe-opt", "ompl:RRTConnect@solvable"}
    assert all(r["cr"] == 0.0 for r in rows if r["success"])  # every success verified: no colliding state
    n = len(rows)
    figure = tmp_path / "planning_planar2.png"
    assert figure.stat().st_size > 1000
    drawn = figure.stat().st_mtime_ns
    run_planning_experiment(cfg)  # a rerun finds everything done: no row, no figure redone
    assert len(log.read_text().splitlines()) == n and figure.stat().st_mtime_ns == drawn


def test_planning_experiment_reads_a_problem_file(tmp_path):
    """A MotionBenchMaker set from ``cssdf problems make``: planned, its outputs named by the file's stem."""
    import pytest

    import cssdf
    from cssdf.errors import InvalidInputError, MissingFileError
    from cssdf.planning.mbm_problems import make_mbm_problems
    from cssdf.scenes import write_problems

    path = tmp_path / "cage_set.json"
    write_problems(make_mbm_problems(cssdf.load_field("panda"), "cage", 1, seed=0), path)
    cfg = PlanningExperimentConfig(robot="panda", problems=1, compare=(), out=str(tmp_path), problem_file=str(path))
    md = run_planning_experiment(cfg)
    assert md.name == "planning_cage_set.md" and str(path) in md.read_text()
    rows = [json.loads(x) for x in (tmp_path / "planning_cage_set.jsonl").read_text().splitlines()]
    assert {r["group"] for r in rows} == {"cage"} and all(r["cr"] == 0.0 for r in rows if r["success"])
    with pytest.raises(InvalidInputError, match="problems for robot panda, not 'planar2'"):
        run_planning_experiment(PlanningExperimentConfig(robot="planar2", out=str(tmp_path), problem_file=str(path)))
    with pytest.raises(MissingFileError, match="cssdf problems make"):
        run_planning_experiment(PlanningExperimentConfig(robot="panda", problem_file=str(tmp_path / "none.json")))
