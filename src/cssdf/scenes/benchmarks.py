"""Benchmark data shipped inside the package, by name (licences beside the files in ``scenes/data/``).

- MotionBenchMaker (BSD-3-Clause, Rice University): Panda scenes in MoveIt's planning-scene YAML and
  the problem files that place them in the robot's frame. Names are the problem files' stems less
  ``_panda``: ``bookshelf_small``, ``box``, ``cage``, ``table_pick``, ...
- robometrics (MIT, NVIDIA / University of Washington): ``robometrics-demo``, five full Panda problems
  (start, goal IK solutions, obstacles with the robot's stand) in cuRobo's benchmark format, and
  ``robometrics-franka-spheres``, cuRobo's Panda sphere set (a reference for ``make bench``).
"""

from __future__ import annotations

import functools
import os
from pathlib import Path

from ..errors import UnknownBenchmarkError

DATA = Path(__file__).parent / "data"
MBM_PROBLEMS = DATA / "motion_bench_maker" / "configs" / "problems"
ROBOMETRICS = {"robometrics-demo": DATA / "robometrics" / "demo_set.yaml"}
FRANKA_SPHERES = DATA / "robometrics" / "franka_spheres.yml"


def scene_names() -> list[str]:
    """The MotionBenchMaker scenes shipped, by name (``Scene.benchmark(name)``). Two problem files
    (kitchen, table_bars) name URDF scenes that MotionBenchMaker's configs do not include: not listed."""
    return list(_scene_names())


@functools.cache
def _scene_names() -> tuple[str, ...]:  # the shipped files do not change: read them once
    return tuple(
        sorted(p.stem.removesuffix("_panda") for p in MBM_PROBLEMS.glob("*_panda.yaml") if _scene_file(p).is_file())
    )


def _scene_file(problem: Path) -> Path:
    for line in problem.read_text().splitlines():
        if line.startswith("scene:"):
            return DATA / "motion_bench_maker" / line.split("package://motion_bench_maker/", 1)[-1].strip()
    return DATA / "missing"


def problem_set_names() -> list[str]:
    """The problem sets shipped, by name (``load_problems(name)``)."""
    return sorted(ROBOMETRICS)


def scene_problem_path(name: str) -> Path:
    """The MotionBenchMaker problem file of a shipped scene; an unknown name lists the valid ones."""
    path = MBM_PROBLEMS / f"{name}_panda.yaml"
    if name not in _scene_names():
        raise UnknownBenchmarkError(f"unknown benchmark scene '{name}'; shipped: {', '.join(scene_names())}")
    return path


def problem_set_path(name: str | os.PathLike) -> Path:
    """A shipped problem set's file (by name) or the path given; a missing file says which it was."""
    if str(name) in ROBOMETRICS:
        return ROBOMETRICS[str(name)]
    path = Path(name)
    if path.suffix.lower() not in (".yaml", ".yml") and not path.exists():
        raise UnknownBenchmarkError(
            f"unknown problem set '{name}'; shipped: {', '.join(problem_set_names())} (or a path to a YAML file)"
        )
    return path
