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


def test_the_baselines_get_their_rows_and_table(tmp_path):
    """``--compare chomp stomp`` on planar2: four rows a problem, judged like ours, and their table."""
    import pytest

    from cssdf.errors import InvalidInputError

    cfg = PlanningExperimentConfig(
        robot="planar2", problems=1, compare=("chomp", "stomp"), out=str(tmp_path), time_limit=2.0
    )
    text = run_planning_experiment(cfg).read_text()
    rows = [json.loads(x) for x in (tmp_path / "planning_planar2.jsonl").read_text().splitlines()]
    mine = {r["method"]: r for r in rows}
    assert {"chomp", "chomp@sampling", "stomp", "stomp@sampling"} <= set(mine)
    for m in ("chomp", "chomp@sampling", "stomp", "stomp@sampling"):
        r = mine[m]
        assert (r["cr"] is None) == (not r["success"]) and r["build_ms"] > 0
        if r["success"]:
            assert r["time_ms"] > 0 and r["duration_s"] > 0 and r["length"] > 0
    assert "## Optimisation baselines" in text and "| chomp@sampling |" in text and "- CHOMP: `waypoints=64" in text
    with pytest.raises(InvalidInputError, match="unknown trajopt"):
        run_planning_experiment(PlanningExperimentConfig(robot="planar2", compare=("trajopt",), out=str(tmp_path)))
    with pytest.raises(InvalidInputError, match="takes a 3-D robot"):
        run_planning_experiment(PlanningExperimentConfig(robot="planar2", compare=("drake-kto",), out=str(tmp_path)))
