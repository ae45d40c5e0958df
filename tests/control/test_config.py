"""MPCConfig: one validated value for every SafeMPC setting, from keywords or YAML."""

import math

import numpy as np
import pytest

import cssdf
from cssdf.control import MPCConfig, SafeMPC
from cssdf.errors import FileFormatError, InvalidInputError, MissingFileError, ShapeError


@pytest.fixture(scope="module")
def field():
    return cssdf.load_field("planar2")


@pytest.mark.parametrize(
    "key, bad",
    [
        ("horizon", 0),
        ("horizon", 2.5),
        ("horizon", True),
        ("dt", -0.01),
        ("dt", float("nan")),
        ("gamma", 0.0),
        ("gamma", float("inf")),
        ("truncation_margin", -0.1),
        ("max_distance", 0.0),
        ("anticipation", float("nan")),
        ("minima", -1),
        ("separation", 0.0),
        ("voxel", -0.02),
        ("coarse_voxel", 0.0),
        ("coarse_voxel", float("inf")),
        ("moving_truncation", "fast"),
        ("lookahead", 0.0),
        ("deadline_s", -1.0),
        ("deadline_s", float("nan")),
        ("proximal", -1.0),
        ("slack_price", 0.0),
        ("max_iter", 0),
        ("Q", [1.0, float("nan")]),
        ("R", "big"),
        ("u_max", [1.0, True]),
    ],
)
def test_a_bad_value_is_a_typed_error_naming_its_key(key, bad):
    with pytest.raises(InvalidInputError, match=key):
        MPCConfig(**{key: bad})


def test_stall_solver_must_be_known():
    with pytest.raises(InvalidInputError, match="stall_solver must be None or one of clarabel, got 'ecos'"):
        MPCConfig(stall_solver="ecos")


def test_defaults_and_derived_values():
    c = MPCConfig()
    assert c.horizon == 10 and c.dt == 0.01 and c.lookahead == 2.0
    assert c.moving_truncation == "coarse" and c.coarse_voxel is None
    assert c.deadline == pytest.approx(0.008)  # 0.8 dt when not given
    assert MPCConfig(dt=0.05).deadline == pytest.approx(0.04)
    assert MPCConfig(deadline_s=0.002).deadline == 0.002
    with pytest.raises(Exception):  # frozen
        c.horizon = 3
    assert c.replace(horizon=3).horizon == 3 and c.horizon == 10
    with pytest.raises(InvalidInputError, match="unknown MPCConfig keys: horizn"):
        c.replace(horizn=3)


def test_yaml_factory(tmp_path):
    path = tmp_path / "mpc.yaml"
    path.write_text("horizon: 5\ndt: 0.02\nQ: [1.0, 2.0]\nlookahead: null\ndeadline_s: 0.015\n")
    c = MPCConfig.from_yaml(path)
    assert c == MPCConfig(horizon=5, dt=0.02, Q=[1.0, 2.0], lookahead=None, deadline_s=0.015)
    assert MPCConfig.from_dict(c.as_dict()) == c
    (tmp_path / "typo.yaml").write_text("horizon: 5\nhorizn: 4\n")
    with pytest.raises(InvalidInputError, match="unknown MPCConfig keys: horizn"):
        MPCConfig.from_yaml(tmp_path / "typo.yaml")
    (tmp_path / "bad.yaml").write_text("horizon: [1\n")
    with pytest.raises(FileFormatError, match="not valid YAML"):
        MPCConfig.from_yaml(tmp_path / "bad.yaml")
    (tmp_path / "list.yaml").write_text("- 1\n- 2\n")
    with pytest.raises(FileFormatError, match="mapping"):
        MPCConfig.from_yaml(tmp_path / "list.yaml")
    with pytest.raises(MissingFileError, match="MPC config not found"):
        MPCConfig.from_yaml(tmp_path / "missing.yaml")
    (tmp_path / "negative.yaml").write_text("gamma: -0.05\n")
    with pytest.raises(InvalidInputError, match="gamma"):
        MPCConfig.from_yaml(tmp_path / "negative.yaml")


def test_safempc_takes_a_config_or_its_keywords(field):
    a = SafeMPC(field, config=MPCConfig(horizon=4, gamma=0.08, lookahead=None, deadline_s=10.0))
    b = SafeMPC(field, horizon=4, gamma=0.08, lookahead=None, deadline_s=10.0)
    assert a.config == b.config and a.H == 4 and a.gamma == 0.08 and a.lookahead is None
    c = SafeMPC(field, config=MPCConfig(horizon=4), gamma=0.08)  # keywords change the config given
    assert c.config.gamma == 0.08 and c.config.horizon == 4
    q, goal = np.zeros(2), np.ones(2)
    assert np.array_equal(a.step(q, goal, None), b.step(q, goal, None))
    with pytest.raises(InvalidInputError, match="unknown SafeMPC keywords: minima_ahed"):
        SafeMPC(field, minima_ahed=0.2)
    with pytest.raises(InvalidInputError, match="config must be an MPCConfig"):
        SafeMPC(field, config={"horizon": 3})
    with pytest.raises(ShapeError):  # the weights' size is checked against the robot
        SafeMPC(field, Q=[1.0, 2.0, 3.0])
    with pytest.raises(InvalidInputError, match="positive semi-definite"):
        SafeMPC(field, R=[[1.0, 0.0], [0.0, -1.0]])
    with pytest.raises(InvalidInputError, match="max_distance must exceed"):
        SafeMPC(field, max_distance=0.01)
    assert math.isclose(SafeMPC(field, Q=2.0).Q[1, 1], 2.0)
