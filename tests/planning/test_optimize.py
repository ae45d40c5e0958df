"""planning/optimize.py: the penalty is C1, the objective's gradient is its derivative, and the safe
objective moves a path out of an obstacle that the non-safe one cuts through."""

import numpy as np
import pytest

from cssdf.errors import InvalidInputError
from cssdf.planning.limits import MotionLimits
from cssdf.planning.optimize import OptimizerConfig, _Objective, initial_knots, optimize, penalty

LIMITS = MotionLimits(np.full(2, -3.0), np.full(2, 3.0), np.full(2, 2.0), np.full(2, 4.0))
CENTRE, RADIUS = np.array([0.0, 0.05]), 0.4


def disc(q):
    """phi of a disc obstacle in a 2-D C-space: exact distance and gradient."""
    d = q - CENTRE
    n = np.linalg.norm(d, axis=1)
    return n - RADIUS, d / n[:, None]


def test_penalty_is_c1_at_the_margin():
    cfg = OptimizerConfig()
    x = np.array([-1e-7, 1e-7])
    v, s = penalty(x, cfg.alpha, cfg.d0)
    assert np.isclose(v[0], v[1], rtol=1e-4) and np.isclose(s[0], s[1], rtol=1e-3)
    h = 1e-6
    for x0 in (-0.5, -0.02, 0.01, 0.05):
        fd = (penalty(np.array([x0 + h]), cfg.alpha, cfg.d0)[0] - penalty(np.array([x0 - h]), cfg.alpha, cfg.d0)[0]) / (2 * h)
        assert np.isclose(fd[0], penalty(np.array([x0]), cfg.alpha, cfg.d0)[1][0], rtol=1e-5)


def test_objective_gradient_matches_finite_differences():
    cfg = OptimizerConfig(alpha=10.0)  # a smooth penalty over this test's scale
    path = np.array([[-1.0, 0.47], [1.0, 0.47]])  # grazing the disc: both branches of the penalty are met
    knots = initial_knots(path, 0.5, 16)
    obj = _Objective(knots, LIMITS, cfg, disc, 0.0, np.zeros(2), np.zeros(2))
    obj._clearance = lambda flat: disc(flat)  # no re-use of old answers in a finite-difference test
    rng = np.random.default_rng(0)
    x = np.concatenate([knots[1:-1].ravel() + 0.05 * rng.standard_normal(knots[1:-1].size), np.log(np.full(len(knots) - 1, 0.4))])
    _, g = obj(x)
    h = 1e-6
    fd = np.array([(obj(x + h * e)[0] - obj(x - h * e)[0]) / (2 * h) for e in np.eye(len(x))])
    assert np.allclose(g, fd, rtol=1e-4, atol=1e-6)


def test_safe_objective_leaves_the_obstacle_the_nonsafe_one_cuts():
    path = np.array([[-1.0, 0.0], [0.0, 0.6], [1.0, 0.0]])  # around the disc
    cfg = OptimizerConfig(max_iterations=60)
    q_safe, T_safe, info = optimize(path, LIMITS, cfg, clearance=disc, margin=0.02)
    q_free, _, _ = optimize(path, LIMITS, OptimizerConfig(safety=0.0, max_iterations=60))
    from cssdf.planning import spline

    z = np.zeros(2)
    s_safe, _ = spline.dense_states(q_safe, T_safe, z, z, 0.01)
    s_free, _ = spline.dense_states(q_free, np.ones(len(q_free) - 1), z, z, 0.01)
    assert disc(s_safe)[0].min() > 0  # safe
    assert disc(s_free)[0].min() < 0  # the shortest path goes through
    assert info["time_scale"] >= 1.0 and np.all(T_safe > 0)


def test_config_checks_and_reads_dicts(tmp_path):
    with pytest.raises(InvalidInputError, match="unknown keys"):
        OptimizerConfig.from_dict({"smoothness": 1.0})
    with pytest.raises(InvalidInputError, match="safety"):
        OptimizerConfig(safety=float("nan"))
    p = tmp_path / "opt.yaml"
    p.write_text("safety: 5.0\nmax_iterations: 3\n")
    assert OptimizerConfig.from_yaml(p).safety == 5.0
