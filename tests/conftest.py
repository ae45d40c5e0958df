from pathlib import Path

import pytest

# the benchmark data shipped in the package (the layout of shared/benchmarks); tests import BENCH from here
from cssdf.scenes.benchmarks import DATA as BENCH  # noqa: F401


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


@pytest.fixture(scope="session")
def demo_problems():
    """The 5 robometrics-demo Panda problems, each with a stand under the robot's base (the mount tests)."""
    import cssdf

    out = cssdf.load_problems("robometrics-demo")
    assert len(out) == 5 and all(any("stand" in o.name for o in p.scene.obstacles) for p in out)
    return out


def shipped_data(path: Path) -> Path:
    assert path.exists(), f"benchmark data missing from the package: {path}"
    return path


@pytest.fixture(scope="session")
def planar_data(tmp_path_factory, planar):
    """A small exact-labelled planar2 dataset (complete strategy), shared by the net and field tests."""
    from cssdf.data.generate import GenerateConfig, generate

    out = tmp_path_factory.mktemp("planar_data")
    generate(planar, out, GenerateConfig(samples=4000, seed=3, shard_size=2000), progress=False)
    return out


@pytest.fixture(scope="session")
def planar_model(tmp_path_factory, planar, planar_data):
    """A CSSDF-Net trained on ``planar_data`` for a few seconds (a small one: width 96, the shipped options)."""
    import torch

    from cssdf.net import NetConfig, TrainConfig, train

    torch.manual_seed(0)
    out = tmp_path_factory.mktemp("planar_model")
    net = NetConfig.for_robot(planar, width=96, depth=3, dropout=0.0, batch_norm=False, activation="silu")
    return train(planar, planar_data, out, TrainConfig(epochs=60, batch_size=128, lr=3e-3), net, progress=False)
