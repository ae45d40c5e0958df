"""Time-optimal timing: within the limits, the trapezoid's closed form on one edge, faster than a
rest-to-rest cubic per edge."""

import numpy as np

from cssdf.planning.timing import time_polyline, time_states


def _peaks(w, t):
    vel = np.diff(w, axis=0) / np.diff(t)[:, None]
    acc = np.diff(vel, axis=0) / (0.5 * (np.diff(t)[1:] + np.diff(t)[:-1]))[:, None]
    return np.abs(vel).max(0), np.abs(acc).max(0)


def test_one_edge_is_the_trapezoid():
    v, a = np.array([1.0, 5.0]), np.array([2.0, 5.0])
    for L in (0.2, 2.0):  # triangle (v never reached) and trapezoid
        w, t = time_polyline(np.array([[0.0, 0.0], [L, 0.0]]), v, a, 0.001)
        want = 2 * np.sqrt(L / a[0]) if L < v[0] ** 2 / a[0] else L / v[0] + v[0] / a[0]
        assert abs(t[-1] - want) < 2e-3 * want


def test_within_limits_and_faster_than_rest_to_rest_cubics():
    rng = np.random.default_rng(0)
    v, a = np.array([2.0, 1.0, 1.5]), np.array([4.0, 2.0, 3.0])
    path = np.cumsum(rng.normal(size=(6, 3)), axis=0)
    w, t = time_polyline(path, v, a, 0.02)
    pv, pa = _peaks(w, t)
    assert np.all(pv <= v * (1 + 1e-9)) and np.all(pa <= a * 1.05)
    d = np.abs(np.diff(path, axis=0))  # rest-to-rest cubics 3u^2 - 2u^3 per edge, the shortest within the limits
    cubic = np.max(np.maximum(1.5 * d / v, np.sqrt(6 * d / a)), axis=1).sum()
    assert t[-1] < cubic
    u = np.linspace(0, 1, 300)[:, None]
    smooth = np.hstack([np.sin(3 * u), u**2, np.cos(2 * u)])
    w, t = time_states(smooth, v, a, 0.01)
    pv, pa = _peaks(w, t)
    assert np.all(pv <= v * (1 + 1e-9)) and np.all(pa <= a * (1 + 1e-9))
    assert np.all(np.diff(t) > 0) and np.allclose(w[0], smooth[0]) and np.allclose(w[-1], smooth[-1])
