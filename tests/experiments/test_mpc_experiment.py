"""The MPC experiment's table written from run logs (``--table-from-log``): what a job stopped part-way
kept, and rows of separate jobs in one table."""

import json

import pytest

from cssdf.cli import main
from cssdf.errors import FileFormatError
from cssdf.experiments.mpc import run_mpc_experiment
from cssdf.experiments.mpc_tables import episode_from_log, log_row


def _row(H, steps, collided, loop_ms, reached, fallbacks=0, mci=2.0, run=0):
    return {
        "H": H,
        "run": run,
        "steps": steps,
        "collided": collided,
        "mci": mci,
        "loop_ms": loop_ms,
        "reached_at": reached,
        "fallbacks": fallbacks,
    }


def _write(path, records):
    path.write_text("\n".join(json.dumps(r) for r in records) + "\n")
    return path


def _table(text):
    return {
        line.split("|")[1].strip(): [c.strip() for c in line.split("|")[1:-1]]
        for line in text.splitlines()
        if line.startswith("| ") and line.split("|")[1].strip().isdigit()
    }


def test_table_from_log(tmp_path):
    rows = [_row(1, 500, 0, 2.0, 3.0), _row(1, 500, 10, 4.0, None, 2, 1.5, run=1), _row(50, 250, 0, 20.0, 2.0, 5)]
    _write(tmp_path / "mpc_planar2.jsonl", rows)  # a log from before logs had a header
    path = run_mpc_experiment("planar2", runs=2, horizons=(1, 10, 50), out=str(tmp_path), table_from_log=True)
    text = path.read_text()
    lines = _table(text)
    assert set(lines) == {"1", "50"}  # the horizons logged, no row for H = 10
    h1 = lines["1"]
    assert (
        h1[1] == "2" and h1[2] == "1.000" and h1[3] == "1" and h1[4] == "2.000"
    )  # runs, CR % (10 of 1000 steps), colliding runs, MCI
    assert h1[5] == "333 (3.00)"  # the step-weighted mean: 3 ms
    assert h1[6] == "3.00 / 4.00"  # the step p99: the median run's / the worst run's (each at its mean here)
    assert h1[7].startswith("1 / 2") and h1[9] == "2" and h1[10] == "0"  # goal, fallbacks, deadline hits
    assert lines["50"][1] == "1" and lines["50"][5] == "50 (20.00)"
    assert f"H = 1: 2 runs from `{tmp_path / 'mpc_planar2.jsonl'}`, a log without its command" in text


def test_rows_of_separate_logs_in_one_table(tmp_path):
    a = _write(
        tmp_path / "a.jsonl",
        [
            {"command": "cssdf experiment mpc --robot panda --runs 2 --horizons 1"},
            _row(1, 100, 0, 10.0, 2.0),
            _row(1, 100, 0, 12.0, 2.5, run=1),
        ],
    )
    b = _write(
        tmp_path / "b.jsonl",
        [{"command": "cssdf experiment mpc --robot panda --runs 1 --horizons 50"}, _row(50, 100, 3, 300.0, None)],
    )
    out = tmp_path / "out"
    assert main(["experiment", "mpc", "--robot", "panda", "--out", str(out), "--table-from-log", str(a), str(b)]) == 0
    text = (out / "mpc_panda.md").read_text()
    lines = _table(text)
    assert (
        list(lines) == ["1", "50"]
        and lines["1"][1] == "2"
        and lines["50"][3] == "1"
        and lines["50"][7].startswith("0 / 1")
    )
    assert "made by `cssdf experiment mpc --robot panda --runs 2 --horizons 1`" in text
    assert "made by `cssdf experiment mpc --robot panda --runs 1 --horizons 50`" in text
    assert f"--table-from-log {a} {b}`" in text  # the command that wrote the table
    with pytest.raises(FileFormatError, match="horizon 1 is logged in both"):
        run_mpc_experiment("panda", out=str(out), table_from_log=True, logs=(a, a))


def test_one_job_split_by_only_makes_one_row(tmp_path):
    """Two logs of one job split by --only (same command but for --only and --out, disjoint runs) give one
    row over both; a run in both, or another job's log, is refused."""
    job = "cssdf experiment mpc --robot panda --runs 100 --horizons 50 --seed 0"
    a = _write(
        tmp_path / "a.jsonl",
        [
            {"command": f"{job} --only 3 4 --out results/a"},
            _row(50, 100, 5, 100.0, 2.0, 1, run=3),
            _row(50, 100, 0, 100.0, 2.0, run=4),
        ],
    )
    b = _write(
        tmp_path / "b.jsonl",
        [
            {"command": f"{job} --only 0 1 --out results/b"},
            _row(50, 100, 0, 400.0, 2.0, run=0),
            _row(50, 100, 0, 400.0, None, 2, run=1),
        ],
    )
    path = run_mpc_experiment("panda", out=str(tmp_path), table_from_log=True, logs=(a, b))
    text = path.read_text()
    h50 = _table(text)["50"]
    assert h50[1] == "4" and h50[3] == "1" and h50[5] == "4 (250.00)" and h50[7].startswith("3 / 4") and h50[9] == "3"
    assert (
        f"2 runs from `{a}`, made by `{job} --only 3 4 --out results/a`; "
        f"2 runs from `{b}`, made by `{job} --only 0 1 --out results/b`" in text
    )
    overlap = _write(
        tmp_path / "c.jsonl", [{"command": f"{job} --only 4 --out results/c"}, _row(50, 100, 0, 100.0, 2.0, run=4)]
    )
    other = _write(
        tmp_path / "d.jsonl",
        [{"command": f"{job} --max-iter 20000 --only 7 --out results/d"}, _row(50, 100, 0, 100.0, 2.0, run=7)],
    )
    for bad in (overlap, other):
        with pytest.raises(FileFormatError, match="horizon 50 is logged in both .* not as one job split by --only"):
            run_mpc_experiment("panda", out=str(tmp_path), table_from_log=True, logs=(a, bad))


def test_log_selection_takes_the_horizons_named(tmp_path):
    long = _write(tmp_path / "long.jsonl", [_row(50, 100, 0, 300.0, 2.0), _row(100, 100, 0, 600.0, 2.0)])
    h50 = _write(
        tmp_path / "h50.jsonl", [{"command": "c50"}, _row(50, 100, 0, 250.0, 2.0), _row(50, 100, 0, 250.0, 2.0, run=1)]
    )
    path = run_mpc_experiment("planar2", out=str(tmp_path), table_from_log=True, logs=(str(h50), f"{long}:100"))
    lines = _table(path.read_text())
    assert list(lines) == ["50", "100"] and lines["50"][1] == "2" and lines["100"][5] == "2 (600.00)"
    with pytest.raises(FileFormatError, match="horizon 50 is logged in both"):
        run_mpc_experiment("planar2", out=str(tmp_path), table_from_log=True, logs=(str(h50), str(long)))
    with pytest.raises(FileFormatError, match="no runs logged for horizon 10"):
        run_mpc_experiment("planar2", out=str(tmp_path), table_from_log=True, logs=(f"{long}:100,10",))


def test_log_row_round_trip():
    # a log of today: the run's p99 step time and deadline hits kept as they were logged
    row = dict(_row(10, 300, 4, 7.5, 2.25, 3, 1.9), p99_ms=21.5, deadline_hits=17)
    ep = episode_from_log(row)
    assert ep.deadline_hits == 17 and ep.p99 == pytest.approx(0.0215) and log_row(10, 0, ep) == row
    old = _row(10, 300, 4, 7.5, 2.25, 3, 1.9)  # a log before them: p99 at the mean step time, no hits
    assert log_row(10, 0, episode_from_log(old)) == dict(old, p99_ms=7.5, deadline_hits=0)
    stalled = dict(_row(50, 300, 0, 7.5, 2.6, 0, 1.5), interior_point=12, p99_ms=8.0, deadline_hits=0)
    assert episode_from_log(stalled).interior_point == 12 and log_row(50, 0, episode_from_log(stalled)) == stalled


def test_table_from_log_bad_log(tmp_path):
    with pytest.raises(FileFormatError, match="not a cssdf MPC experiment log"):
        run_mpc_experiment("planar2", out=str(tmp_path), table_from_log=True)  # missing
    (tmp_path / "mpc_planar2.jsonl").write_text('{"H": 1, "steps": 5}\n')
    with pytest.raises(FileFormatError, match="not a cssdf MPC experiment log"):
        run_mpc_experiment("planar2", out=str(tmp_path), table_from_log=True)
    (tmp_path / "mpc_planar2.jsonl").write_text(
        '{"H": 7, "run": 0, "steps": 5, "collided": 0, "mci": 1, "loop_ms": 1, "reached_at": null, "fallbacks": 0}\n'
    )
    with pytest.raises(FileFormatError, match="horizon 7 is not one of"):
        run_mpc_experiment("planar2", out=str(tmp_path), table_from_log=True)
    (tmp_path / "mpc_planar2.jsonl").write_text('{"command": "x"}\n')
    with pytest.raises(FileFormatError, match="no runs logged"):
        run_mpc_experiment("planar2", out=str(tmp_path), table_from_log=True)


def test_only_replays_a_run_as_it_ran_in_the_job(tmp_path, planar_mpc_job):
    """``--only I``: run I alone, logged under its own index, with the command that replays it; its
    record is the whole job's (the sensor's draws for the runs before it are made and dropped)."""
    whole, alone = planar_mpc_job, tmp_path / "alone"
    assert (
        main(
            [
                "experiment",
                "mpc",
                "--robot",
                "planar2",
                "--runs",
                "2",
                "--horizons",
                "1",
                "--seed",
                "3",
                "--only",
                "1",
                "--out",
                str(alone),
            ]
        )
        == 0
    )
    log = [json.loads(line) for line in (alone / "mpc_planar2.jsonl").read_text().splitlines()]
    assert log[0]["command"].endswith(
        f"--horizons 1 --seed 3 --lookahead 2 --only 1 --out {alone}"
    )  # the default, written out
    assert len(log) == 2 and log[1]["run"] == 1
    ran = [json.loads(line) for line in (whole / "mpc_planar2.jsonl").read_text().splitlines()][2]
    assert ran["run"] == 1
    timing = ("loop_ms", "p99_ms", "deadline_hits")  # the step's time, and what the deadline cut by it
    assert {k: v for k, v in log[1].items() if k not in timing} == {k: v for k, v in ran.items() if k not in timing}
    with pytest.raises(Exception, match="--only takes runs 0 .. 1"):
        run_mpc_experiment("planar2", runs=2, horizons=(1,), out=str(alone), only=(2,))


def test_controller_flags_round_trip_through_the_logged_command():
    """A job's controller keywords are logged as the flags that set them, and those flags parse back to
    the same keywords (``--slack-price`` for ``slack_price``; ints stay ints, names stay names)."""
    import argparse
    import shlex

    from cssdf.experiments.controller_flags import add_controller_flags, controller_keywords
    from cssdf.experiments.mpc_tables import command_line

    ap = argparse.ArgumentParser()
    add_controller_flags(ap)
    kw = {"slack_price": 1000.0, "proximal": 0.01, "max_iter": 2000000, "stall_solver": "clarabel", "lookahead": 2.0}
    cmd = command_line("planar2", 10, 0, "results/x", None, (1,), kw)
    assert "--slack-price 1000" in cmd and "--proximal 0.01" in cmd and "--max-iter 2000000" in cmd
    assert "--stall-solver clarabel" in cmd and "--lookahead 2" in cmd
    args, _ = ap.parse_known_args(shlex.split(cmd)[3:])
    assert controller_keywords(args) == kw
    off = command_line("planar2", 10, 0, "results/x", None, (1,), {"lookahead": None})  # SafeMPC(lookahead=None)
    assert "--lookahead off" in off
    assert controller_keywords(ap.parse_known_args(shlex.split(off)[3:])[0]) == {"lookahead": None}
    assert controller_keywords(ap.parse_known_args(["--lookahead", "OFF"])[0]) == {"lookahead": None}
    assert controller_keywords(ap.parse_known_args([])[0]) == {}  # no flag: SafeMPC's default


def test_a_killed_job_resumes_from_its_log(tmp_path, planar_mpc_job):
    """Run again, the same command continues a killed job: the runs its log holds are kept (not rerun),
    a line cut short by the kill is dropped, and the runs after are those of the whole job (same sensor
    noise). A log of another command is started afresh."""
    whole, killed = planar_mpc_job, tmp_path / "killed"
    ran = (whole / "mpc_planar2.jsonl").read_text().splitlines()
    first = json.loads(ran[1])
    first["steps"] = 7  # marks the kept record: a rerun run would log its own 500 steps
    killed.mkdir()
    (killed / "mpc_planar2.jsonl").write_text(
        ran[0].replace(str(whole), str(killed)) + "\n" + json.dumps(first) + "\n" + ran[2][: len(ran[2]) // 2]
    )
    run_mpc_experiment("planar2", runs=2, horizons=(1,), out=str(killed), seed=3, only=(0, 1))
    log = [json.loads(line) for line in (killed / "mpc_planar2.jsonl").read_text().splitlines()]
    assert [r["run"] for r in log[1:]] == [0, 1] and log[1]["steps"] == 7
    strip = lambda r: {k: v for k, v in r.items() if k not in ("loop_ms", "p99_ms", "deadline_hits")}  # noqa: E731
    assert [strip(r) for r in log[2:]] == [strip(json.loads(line)) for line in ran[2:]]
    assert "| 1 | 2 |" in (killed / "mpc_planar2.md").read_text()  # the table counts the kept run
    run_mpc_experiment("planar2", runs=1, horizons=(1,), out=str(killed), seed=4, only=(0,))  # another command
    log = [json.loads(line) for line in (killed / "mpc_planar2.jsonl").read_text().splitlines()]
    assert len(log) == 2 and "--seed 4" in log[0]["command"]
    # a log made while the look-ahead was off by default has no flag: not this job's, though the job sets no flag either
    header = json.loads((killed / "mpc_planar2.jsonl").read_text().splitlines()[0])
    old = {"command": header["command"].replace(" --lookahead 2", "")}
    (killed / "mpc_planar2.jsonl").write_text(json.dumps(old) + "\n" + json.dumps(first) + "\n")
    run_mpc_experiment("planar2", runs=1, horizons=(1,), out=str(killed), seed=4, only=(0,))
    log = [json.loads(line) for line in (killed / "mpc_planar2.jsonl").read_text().splitlines()]
    assert log[0] == header and len(log) == 2 and log[1]["steps"] == 500
