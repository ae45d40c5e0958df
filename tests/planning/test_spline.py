"""planning/spline.py: the trajectory's algebra against numerical derivatives."""

import numpy as np
import pytest
import torch

from cssdf.planning import spline


@pytest.fixture
def traj():
    g = torch.Generator().manual_seed(0)
    q = torch.randn(6, 3, generator=g, dtype=torch.float64)
    T = torch.rand(5, generator=g, dtype=torch.float64) + 0.4
    vs, ve = torch.tensor([0.1, -0.2, 0.0], dtype=torch.float64), torch.zeros(3, dtype=torch.float64)
    return q, T, vs, ve, spline.knot_accelerations(q, T, vs, ve)


def test_spline_is_c2_with_its_end_velocities(traj):
    q, T, vs, ve, m = traj
    ends = torch.tensor([0.0, 1.0], dtype=torch.float64)
    v = spline.velocities(q, m, T, ends)
    assert torch.allclose(v[0, 0], vs) and torch.allclose(v[-1, -1], ve)
    assert torch.allclose(v[:-1, 1], v[1:, 0])  # velocity continuous at the knots
    x = spline.sample(q, m, T, ends)
    assert torch.allclose(x[:, 0], q[:-1]) and torch.allclose(x[:, 1], q[1:])
    # the velocity is the time derivative of the position; the acceleration the derivative of the velocity
    s, h = torch.tensor([0.3], dtype=torch.float64), 1e-6
    fd = (spline.sample(q, m, T, s + h) - spline.sample(q, m, T, s - h)) / (2 * h) / T[:, None, None]
    assert torch.allclose(fd, spline.velocities(q, m, T, s), atol=1e-6)
    acc = (spline.velocities(q, m, T, s + h) - spline.velocities(q, m, T, s - h)) / (2 * h) / T[:, None, None]
    assert torch.allclose(acc[:, 0], 0.7 * m[:-1] + 0.3 * m[1:], atol=1e-5)


def test_smoothness_is_the_integral_of_squared_acceleration(traj):
    q, T, _, _, m = traj
    s = torch.linspace(0, 1, 20001, dtype=torch.float64)
    a = (1 - s)[None, :, None] * m[:-1, None] + s[None, :, None] * m[1:, None]
    numeric = ((a**2).sum(2).mean(1) * T).sum()
    assert torch.isclose(spline.smoothness(m, T), numeric, rtol=1e-4)


def test_peak_speed_and_time_scale(traj):
    q, T, _, _, m = traj
    dense = spline.velocities(q, m, T, torch.linspace(0, 1, 4001, dtype=torch.float64)).abs().amax((0, 1)).numpy()
    peak = spline.peak_speed(q.numpy(), m.numpy(), T.numpy())
    assert np.all(peak >= dense - 1e-12) and np.allclose(peak, dense, rtol=1e-4)
    vel, acc = np.full(3, 0.5), np.full(3, 0.8)
    k = spline.time_scale(q.numpy(), m.numpy(), T.numpy(), vel, acc)
    T2 = torch.as_tensor(T.numpy() * k)
    m2 = spline.knot_accelerations(q, T2, torch.zeros(3, dtype=torch.float64), torch.zeros(3, dtype=torch.float64))
    # rest-to-rest: scaling T scales velocities by 1/k and accelerations by 1/k^2
    q0 = spline.knot_accelerations(q, T, torch.zeros(3, dtype=torch.float64), torch.zeros(3, dtype=torch.float64))
    k0 = spline.time_scale(q.numpy(), q0.numpy(), T.numpy(), vel, acc)
    T3 = torch.as_tensor(T.numpy() * k0)
    m3 = spline.knot_accelerations(
        q, T3, torch.zeros(3, dtype=torch.float64), torch.zeros(3, dtype=torch.float64)
    ).numpy()
    assert np.all(spline.peak_speed(q.numpy(), m3, T3.numpy()) <= vel * (1 + 1e-6)) and np.all(
        np.abs(m3) <= acc * (1 + 1e-6)
    )
    assert m2.shape == m.shape


def test_dense_states_step_and_ends(traj):
    q, T, _, _, _ = traj
    z = np.zeros(3)
    states, times = spline.dense_states(q.numpy(), T.numpy(), z, z, 0.05)
    assert np.linalg.norm(np.diff(states, axis=0), axis=1).max() <= 0.05 + 1e-12
    assert np.allclose(states[0], q[0]) and np.allclose(states[-1], q[-1])
    assert np.all(np.diff(times) > 0) and np.isclose(times[-1], T.sum().item())
