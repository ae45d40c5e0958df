"""planning/optimize.py: the penalty is C1, the objective's gradient is its derivative, and the safe
objective moves a path out of an obstacle that the non-safe one cuts through."""

import numpy as np
import pytest

from cssdf.errors import InvalidInputError
from cssdf.robots.motion import MotionLimits
import torch

from cssdf.planning import spline
from cssdf.planning.objective import CLIP, REASK, SplineObjective, knot_accelerations
from cssdf.planning.optimize import OptimizerConfig, initial_knots, optimize, penalty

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
        fd = (penalty(np.array([x0 + h]), cfg.alpha, cfg.d0)[0] - penalty(np.array([x0 - h]), cfg.alpha, cfg.d0)[0]) / (
            2 * h
        )
        assert np.isclose(fd[0], penalty(np.array([x0]), cfg.alpha, cfg.d0)[1][0], rtol=1e-5)


class _Exact(SplineObjective):
    """The objective with the field asked at every evaluation (no expansion): what the gradient must
    differentiate in a finite-difference test."""

    def __call__(self, x):
        self._linear = None  # every sample asked again, not only the moved ones
        self.linearise(x)
        return super().__call__(x)


def truncated_disc(cap):
    """``disc`` as the field answers it under a truncation: ``cap`` and gradient 0 beyond it."""

    def f(q):
        phi, g = disc(q)
        return np.minimum(phi, cap), np.where((phi >= cap)[:, None], 0.0, g)

    return f


def _setup(vel=(0.0, 0.0)):
    cfg = OptimizerConfig(alpha=10.0)  # a smooth penalty over this test's scale
    path = np.array([[-1.0, 0.47], [1.0, 0.47]])  # grazing the disc, outside the margin (the branches inside
    # it: test_the_kernel_off_its_expansion_points_matches_the_numpy_references)
    knots = initial_knots(path, 0.5, 16)
    rng = np.random.default_rng(0)
    x = np.concatenate(
        [
            knots[1:-1].ravel() + 0.05 * rng.standard_normal(knots[1:-1].size),
            np.log(0.4 + 0.3 * rng.random(len(knots) - 1)),
        ]
    )
    return cfg, knots, x, np.asarray(vel, float)


@pytest.mark.parametrize("vel", [(0.0, 0.0), (0.3, -0.2)])
def test_objective_gradient_matches_finite_differences(vel):
    # tight limits, so that the velocity, acceleration and box terms are active too
    limits = MotionLimits(np.full(2, -1.2), np.full(2, 1.2), np.full(2, 0.8), np.full(2, 1.0))
    cfg, knots, x, v = _setup(vel)
    obj = _Exact(knots, limits, cfg, truncated_disc(cfg.reach), 0.0, v, -v)
    value, g = obj(x)
    assert all(obj.last_terms[k] > 0 for k in ("smooth", "time", "time_reg", "length", "limits", "safety"))
    h = 1e-6
    fd = np.array([(obj(x + h * e)[0] - obj(x - h * e)[0]) / (2 * h) for e in np.eye(len(x))])
    assert np.allclose(g, fd, rtol=1e-4, atol=1e-6)


def test_numpy_spline_matches_the_torch_reference():
    """The objective's numpy spline (planning/objective.py) against planning/spline.py on the same input."""
    cfg, knots, x, v = _setup((0.2, 0.1))
    obj = SplineObjective(knots, LIMITS, cfg, None, 0.0, v, -v)
    q, T = obj.unpack(x)
    m, _, dq = knot_accelerations(q, T, v, -v)
    qt, Tt = torch.as_tensor(q), torch.as_tensor(T)
    m_ref = spline.knot_accelerations(qt, Tt, torch.as_tensor(v), torch.as_tensor(-v))
    s = torch.as_tensor(obj.s)
    assert np.allclose(m, m_ref.numpy(), atol=1e-12)
    assert np.allclose(obj.samples(q, m, T), spline.sample(qt, m_ref, Tt, s).numpy(), atol=1e-12)
    assert np.allclose(obj.velocities(q, m, T, dq), spline.velocities(qt, m_ref, Tt, s).numpy(), atol=1e-12)
    obj(x)
    assert np.isclose(obj.last_terms["smooth"], cfg.smooth * float(spline.smoothness(m_ref, Tt)), rtol=1e-12)


def _numpy_terms(obj, x, cfg, limits, v):
    """The limits and safety terms from the numpy references (samples, velocities, expansion, penalty)."""
    q, T = obj.unpack(x)
    m, _, dq = knot_accelerations(q, T, v, -v)
    X, V = obj.samples(q, m, T), obj.velocities(q, m, T, dq)
    lim = cfg.limits * (
        100 * (np.maximum(limits.lower - X, 0) ** 2).sum()
        + 100 * (np.maximum(X - limits.upper, 0) ** 2).sum()
        + (np.maximum(np.abs(V) / limits.velocity - 1, 0) ** 2).sum()
        + (np.maximum(np.abs(m) / limits.acceleration - 1, 0) ** 2).sum()
    )
    phi, _ = obj.expansion(X.reshape(-1, len(v)))
    return lim, cfg.safety / cfg.samples_per_segment * penalty(phi - obj.margin, cfg.alpha, cfg.d0)[0].sum()


def test_the_kernel_off_its_expansion_points_matches_the_numpy_references():
    """Input: a path straight through the disc (every branch of the penalty: outside, inside the margin,
    past CLIP), the field asked once, then the trajectory moved 0.15 rad off it (near and far samples
    both evaluated away from their expansion points), tight limits. Outcome: the kernel's limits and safety
    terms are the numpy references' to 1e-12, and its gradient, with the expansion held, is the finite
    difference of its value."""
    limits = MotionLimits(np.full(2, -1.2), np.full(2, 1.2), np.full(2, 0.8), np.full(2, 1.0))
    cfg = OptimizerConfig(alpha=10.0)
    knots = initial_knots(np.array([[-1.0, 0.1], [1.0, 0.1]]), 0.5, 16)  # 5 cm beside the centre
    rng = np.random.default_rng(1)
    x = np.concatenate([knots[1:-1].ravel(), np.log(0.4 + 0.3 * rng.random(len(knots) - 1))])
    v = np.array([0.3, -0.2])
    obj = SplineObjective(knots, limits, cfg, truncated_disc(0.02 + cfg.reach), 0.02, v, -v)
    obj.linearise(x)
    far, phi0 = obj._linear[3], obj._linear[1]
    assert far.any() and (~far).any() and (phi0 - 0.02 < -CLIP * cfg.d0).any()  # beyond CLIP inside
    y = x + 0.15 * rng.standard_normal(len(x))
    value, g = obj(y)
    lim, safety = _numpy_terms(obj, y, cfg, limits, v)
    assert np.isclose(obj.last_terms["limits"], lim, rtol=1e-12) and obj.last_terms["limits"] > 0
    assert np.isclose(obj.last_terms["safety"], safety, rtol=1e-12) and safety > 0
    h = 1e-6
    fd = np.array([(obj(y + h * e)[0] - obj(y - h * e)[0]) / (2 * h) for e in np.eye(len(y))])
    assert np.allclose(g, fd, rtol=1e-5, atol=1e-6)


def test_the_objective_asked_before_a_linearisation_asks_the_field_itself():
    cfg, knots, x, v = _setup()
    obj = SplineObjective(knots, LIMITS, cfg, truncated_disc(0.5), 0.0, v, -v)
    value, _ = obj(x)
    assert obj.linearisations == 1 and obj.asked == len(obj._samples_of(x)) and obj.last_terms["safety"] > 0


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


def test_a_relinearisation_asks_only_the_samples_that_moved():
    """Input: ``_setup``'s trajectory on the truncated disc; then one interior control point moved by 0.2 rad.
    Outcome: the second call asks the field exactly at the samples more than ``REASK * reach`` from their
    expansion points; every other sample keeps its expansion point, value and gradient."""
    cfg, knots, x, v = _setup()
    asked = []

    def field(q):
        asked.append(q.copy())
        return truncated_disc(0.5)(q)

    obj = SplineObjective(knots, LIMITS, cfg, field, 0.0, v, -v)
    obj.linearise(x)
    first = tuple(a.copy() for a in obj._linear)
    assert len(asked[0]) == len(first[0]) and obj.asked == len(first[0])
    y = x.copy()
    y[2:4] += 0.2  # the second interior control point: the samples of its two segments move
    moved = np.linalg.norm(obj._samples_of(y) - first[0], axis=1) > REASK * cfg.reach
    assert 0 < moved.sum() < len(moved)
    obj.linearise(y)
    assert np.array_equal(asked[1], obj._samples_of(y)[moved])
    assert obj.asked == len(first[0]) + moved.sum() and obj.linearisations == 2
    for kept, now in zip(first, obj._linear):
        assert np.array_equal(kept[~moved], now[~moved])
    phi, g = truncated_disc(0.5)(obj._samples_of(y)[moved])
    far = phi >= cfg.reach
    assert np.array_equal(obj._linear[1][moved], phi) and np.array_equal(obj._linear[3][moved], far)
    assert np.array_equal(obj._linear[2][moved], np.where(far[:, None], 0.0, g))
