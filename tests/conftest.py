import os
from pathlib import Path

import pytest

SHARED = Path(os.environ.get("CSSDF_SHARED", Path(__file__).resolve().parents[1] / ".." / "shared")).resolve()
BENCH = SHARED / "benchmarks"


@pytest.fixture(scope="session")
def panda():
    import cssdf

    return cssdf.load_robot("panda")


@pytest.fixture(scope="session")
def planar():
    import cssdf

    return cssdf.load_robot("planar2")


@pytest.fixture(scope="session")
def panda_checker(panda):
    from cssdf.geometry.checker import ExactChecker

    return ExactChecker(panda)


def shared_or_skip(path: Path) -> Path:
    if not path.exists():
        pytest.skip(f"shared benchmark data not found at {path}")
    return path
