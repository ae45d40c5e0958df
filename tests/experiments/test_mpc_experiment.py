"""The MPC experiment's table written from its log (``--table-from-log``): what a job stopped part-way
kept."""

import json

import pytest

from cssdf.errors import FileFormatError
from cssdf.experiments.mpc import run_mpc_experiment


def _row(H, steps, collided, loop_ms, reached, fallbacks=0, mci=2.0):
    return {"H": H, "steps": steps, "collided": collided, "mci": mci, "loop_ms": loop_ms, "reached_at": reached, "fallbacks": fallbacks}


def test_table_from_log(tmp_path):
    rows = [_row(1, 500, 0, 2.0, 3.0), _row(1, 500, 10, 4.0, None, 2, 1.5), _row(50, 250, 0, 20.0, 2.0, 5)]
    (tmp_path / "mpc_planar2.jsonl").write_text("\n".join(json.dumps(r) for r in rows) + "\n")
    path = run_mpc_experiment("planar2", runs=2, horizons=(1, 10, 50), out=str(tmp_path), table_from_log=True)
    text = path.read_text()
    lines = {line.split("|")[1].strip(): [c.strip() for c in line.split("|")[1:-1]] for line in text.splitlines() if line.startswith("| 1 ") or line.startswith("| 50 ")}
    assert set(lines) == {"1", "50"}  # the horizons logged, no row for H = 10
    h1 = lines["1"]
    assert h1[1] == "2" and h1[2] == "1.000" and h1[3] == "1" and h1[4] == "2.000"  # runs, CR % (10 of 1000 steps), colliding runs, MCI
    assert h1[5] == "333 (3.00)"  # the step-weighted mean: 3 ms
    assert h1[6].startswith("1 / 2") and h1[8] == "2"
    assert lines["50"][1] == "1" and lines["50"][5] == "50 (20.00)"
    assert "--horizons 1 50" in text and "(H = 1: 2, H = 50: 1)" in text


def test_table_from_log_bad_log(tmp_path):
    with pytest.raises(FileFormatError, match="not a cssdf MPC experiment log"):
        run_mpc_experiment("planar2", out=str(tmp_path), table_from_log=True)  # missing
    (tmp_path / "mpc_planar2.jsonl").write_text('{"H": 1, "steps": 5}\n')
    with pytest.raises(FileFormatError, match="not a cssdf MPC experiment log"):
        run_mpc_experiment("planar2", out=str(tmp_path), table_from_log=True)
    (tmp_path / "mpc_planar2.jsonl").write_text("")
    with pytest.raises(FileFormatError, match="no runs logged"):
        run_mpc_experiment("planar2", out=str(tmp_path), table_from_log=True)
