"""``cssdf warmup``: every part runs and says what it spent, in this process or in spawned ones."""

import os

from cssdf.cli import warmup_kernels


def test_warm_up_runs_every_part_and_reports_each(capsys):
    dt = warmup_kernels.warm_up(processes=1)
    out = capsys.readouterr().out.splitlines()
    assert out[0] == f"cssdf: compiling the CPU kernels ({warmup_kernels.WARMUP_TIME} the first time, then cached)"
    assert out[1].startswith(f"cssdf: kernels ready ({dt:.1f} s; ")
    assert [p.split(" ")[0] for p in out[1].split("; ")[1].rstrip(")").split(", ")] == [
        p.__name__ for p in warmup_kernels.PARTS
    ]


def pid_part() -> float:
    """A stand-in part: returns the id of the process that ran it."""
    return float(os.getpid())


def test_parts_run_in_spawned_processes_and_report_in_order(capsys):
    warmup_kernels.warm_up(processes=2, parts=(pid_part, pid_part))
    said = capsys.readouterr().out.splitlines()[1].split("; ")[1].rstrip(")").split(", ")
    pids = [int(s.split(" ")[1]) for s in said]
    assert [s.split(" ")[0] for s in said] == ["pid_part", "pid_part"]
    assert os.getpid() not in pids
