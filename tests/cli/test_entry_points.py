"""One entry per job: every experiment and benchmark is a ``cssdf`` subcommand."""

import re
from pathlib import Path

import pytest

from cssdf.bench.__main__ import BENCHMARKS
from cssdf.cli import build_parser, main
from cssdf.cli.experiment import FORWARDED

SRC = Path(__file__).resolve().parents[2] / "src" / "cssdf"


def test_every_experiment_with_a_main_is_a_subcommand():
    """A module of experiments/ runnable as ``python -m`` is also ``cssdf experiment NAME``."""
    runnable = sorted(
        p.stem
        for p in (SRC / "experiments").glob("*.py")
        if re.search(r'^if __name__ == "__main__"', p.read_text(), re.M)
    )
    reached = sorted(m.rsplit(".", 1)[1] for m, _ in FORWARDED.values())
    assert runnable == reached
    sub = next(a for a in build_parser()._actions if a.dest == "command").choices["experiment"]
    names = set(next(a for a in sub._actions if a.dest == "experiment").choices)
    assert names == {"ablation", "planning", "mpc", *FORWARDED}


@pytest.mark.parametrize("name", sorted(FORWARDED))
def test_a_forwarded_experiment_answers_its_own_help(name, capsys):
    with pytest.raises(SystemExit) as e:
        main(["experiment", name, "--help"])
    assert e.value.code == 0 and capsys.readouterr().out.startswith("usage: python -m cssdf.")


def test_every_benchmark_is_a_subcommand(capsys):
    assert set(BENCHMARKS) == {
        "fk",
        "spheres",
        "checker",
        "data",
        "latency",
        "near_obstacles",
        "pointwise",
        "ray",
        "mpc",
        "proximity",
    }
    with pytest.raises(SystemExit) as e:
        main(["bench", "nope"])
    assert e.value.code == 2 and "unknown benchmark nope" in capsys.readouterr().err


def test_relabel_is_a_subcommand(tmp_path, capsys):
    assert main(["relabel", str(tmp_path / "none")]) == 2
    assert capsys.readouterr().err.startswith("cssdf: error: no dataset in")


def test_package_is_a_subcommand(capsys):
    with pytest.raises(SystemExit) as e:
        main(["package", "--help"])
    assert e.value.code == 0 and capsys.readouterr().out.startswith("usage: cssdf package")
