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
