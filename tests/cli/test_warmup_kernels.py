"""``cssdf warmup``: every part runs and says what it spent; the parts can be sent to spawned processes."""

import pickle

from cssdf.cli import warmup_kernels


def test_warm_up_runs_every_part_and_reports_each(capsys):
    dt = warmup_kernels.warm_up(processes=1)
    out = capsys.readouterr().out.splitlines()
    assert out[0] == f"cssdf: compiling the CPU kernels ({warmup_kernels.WARMUP_TIME} the first time, then cached)"
    assert out[1].startswith(f"cssdf: kernels ready ({dt:.1f} s; ")
    assert [p.split(" ")[0] for p in out[1].split("; ")[1].rstrip(")").split(", ")] == [
        p.__name__ for p in warmup_kernels.PARTS
    ]


def test_the_parts_are_module_level_functions_a_spawned_process_can_run():
    for part in warmup_kernels.PARTS:
        assert pickle.loads(pickle.dumps(part)) is part
