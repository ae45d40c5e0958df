"""build/config.py: BuildConfig's checks (a typed error naming the field, before any work), the budget in
seconds, the model's name, and the dict / YAML round trip."""

import math

import pytest
import yaml

from cssdf.build.config import DATA_SHARE, PHASES, SHIP_SHARE, BuildConfig
from cssdf.errors import FileFormatError, InvalidInputError, MissingFileError


def test_defaults_budget_and_name():
    cfg = BuildConfig(robot="arm.urdf", out="models/arm")
    assert cfg.budget_hours == 2.0 and cfg.budget_s == 7200.0
    assert cfg.robot_name == "arm" and BuildConfig(robot="arm.urdf", out="models/arm", name="ur5x").robot_name == "ur5x"
    assert BuildConfig(robot="a", out="o", budget_hours=0.005).budget_s == pytest.approx(18.0, abs=1e-12)
    assert BuildConfig(robot="a", out="o", budget_hours=1).budget_s == 3600.0  # an int is a number
    assert (cfg.lock, cfg.workers, cfg.device, cfg.width, cfg.depth) == ({}, 0, "cpu", 216, 5)
    assert BuildConfig(robot="a", out="o", device="cuda:1").device == "cuda:1"
    # the split of the budget: data and shipping shares, training the rest in phases that fill it
    assert 0 < DATA_SHARE + SHIP_SHARE < 1 and math.isclose(sum(share for _, share in PHASES), 1.0)


@pytest.mark.parametrize(
    "kw, message",
    [
        ({"robot": ""}, "BuildConfig.robot must be a non-empty path or name, got ''"),
        ({"out": None}, "BuildConfig.out must be a non-empty path or name, got None"),
        ({"srdf": ""}, "BuildConfig.srdf must be None or a non-empty string, got ''"),
        ({"spheres": 3}, "BuildConfig.spheres must be None or a non-empty string, got 3"),
        ({"ray": ""}, "BuildConfig.ray must be None or a non-empty string, got ''"),
        ({"lock": {"j1": float("nan")}}, "BuildConfig.lock must map joint names to finite numbers, got {'j1': nan}"),
        ({"lock": {"j1": True}}, "BuildConfig.lock must map joint names to finite numbers, got {'j1': True}"),
        ({"lock": {1: 0.0}}, "BuildConfig.lock must map joint names to finite numbers, got {1: 0.0}"),
        ({"lock": [("j1", 0.0)]}, "BuildConfig.lock must map joint names to finite numbers, got [('j1', 0.0)]"),
        ({"budget_hours": 0}, "budget_hours must be a positive number, got 0"),
        ({"budget_hours": -1.0}, "budget_hours must be a positive number, got -1.0"),
        ({"budget_hours": math.inf}, "budget_hours must be a positive number, got inf"),
        ({"budget_hours": math.nan}, "budget_hours must be a positive number, got nan"),
        ({"budget_hours": True}, "budget_hours must be a positive number, got True"),
        ({"budget_hours": "2"}, "budget_hours must be a positive number, got '2'"),
        ({"workers": -1}, "workers must be an int >= 0, got -1"),
        ({"seed": 1.5}, "seed must be an int >= 0, got 1.5"),
        ({"device": "gpu"}, "device must be 'cpu' or 'cuda[:N]', got 'gpu'"),
        ({"device": None}, "device must be 'cpu' or 'cuda[:N]', got None"),
        ({"width": 0}, "width must be an int >= 1, got 0"),
        ({"depth": True}, "depth must be an int >= 1, got True"),
        ({"batch_size": 0}, "batch_size must be an int >= 1, got 0"),
        ({"sphere_budget": 2.0}, "sphere_budget must be an int >= 1, got 2.0"),
        ({"estimate_samples": -5}, "estimate_samples must be an int >= 1, got -5"),
    ],
)
def test_bad_fields_are_refused_by_name(kw, message):
    args = {"robot": "arm.urdf", "out": "models/arm", **kw}
    with pytest.raises(InvalidInputError) as err:
        BuildConfig(**args)
    assert str(err.value) == message


def test_dict_and_yaml_round_trip(tmp_path):
    cfg = BuildConfig(
        robot="arm.urdf",
        out="models/arm",
        srdf="arm.srdf",
        name="arm2",
        lock={"wrist": 0.5},
        budget_hours=0.25,
        workers=2,
        seed=7,
        width=32,
        depth=2,
        batch_size=64,
        estimate_samples=100,
    )
    doc = cfg.to_dict()
    assert doc["lock"] == {"wrist": 0.5} and doc["budget_hours"] == 0.25 and len(doc) == 16
    assert BuildConfig.from_dict(doc) == cfg
    path = tmp_path / "build.yaml"
    path.write_text(yaml.safe_dump(doc))
    back = BuildConfig.from_yaml(path)
    assert back == cfg and back.budget_s == 900.0
    # a config file with a few keys: the rest are the defaults
    path.write_text("robot: arm.urdf\nout: models/arm\nbudget_hours: 0.5\n")
    assert BuildConfig.from_yaml(path) == BuildConfig(robot="arm.urdf", out="models/arm", budget_hours=0.5)


def test_bad_dicts_and_files(tmp_path):
    with pytest.raises(InvalidInputError, match=r"^BuildConfig.from_dict takes a dict, got list$"):
        BuildConfig.from_dict([("robot", "arm.urdf")])
    with pytest.raises(InvalidInputError, match=r"^unknown BuildConfig keys: budget, hours$"):
        BuildConfig.from_dict({"robot": "a", "out": "o", "hours": 1, "budget": 1})
    with pytest.raises(InvalidInputError, match=r"^budget_hours must be a positive number, got -2$"):
        BuildConfig.from_dict({"robot": "a", "out": "o", "budget_hours": -2})
    with pytest.raises(MissingFileError, match="build config not found"):
        BuildConfig.from_yaml(tmp_path / "none.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("robot: [unclosed\n")
    with pytest.raises(FileFormatError, match="is not valid YAML"):
        BuildConfig.from_yaml(bad)
    bad.write_text("- robot\n- out\n")
    with pytest.raises(FileFormatError, match="must hold a mapping of keys to values, got list"):
        BuildConfig.from_yaml(bad)


def test_missing_required_keys_are_a_typed_error():
    with pytest.raises(
        InvalidInputError, match=r"^BuildConfig needs out \(the robot's URDF or name, the model folder\)$"
    ):
        BuildConfig.from_dict({"robot": "arm.urdf"})
