"""Time-optimal timing of a geometric path under joint velocity and acceleration limits (TOPP by
reachability analysis, as TOPP-RA: Pham and Pham 2018), compiled.

The path is given by states ``q_i`` at path parameters ``s_i`` (``i = 0 .. N-1``) with ``q' = dq/ds`` and
``q'' = d^2q/ds^2`` there. Unknowns: ``x_i = sdot_i^2`` and, on each interval, ``u_i = sddot`` with
``x_{i+1} = x_i + 2 (s_{i+1} - s_i) u_i``. Constraints at every i and joint j: ``|q'_j| sqrt(x_i) <= v_j``
and ``|q'_j u_i + q''_j x_i| <= a_j``; rest at both ends and wherever ``stop`` is set (a polyline's
vertices, where the direction jumps). A backward pass gives each i the largest ``x_i`` from which the end
can still be reached (the controllable set ``[0, K_i]``, found by bisection on the convex feasible set of
one step); a forward pass then takes the largest admissible ``u_i`` that stays controllable. Times follow
from ``dt_i = 2 ds_i / (sqrt(x_i) + sqrt(x_{i+1}))``.

``time_polyline`` times a polyline (straight edges: ``q''`` = 0 inside an edge, rest at every vertex:
each edge is the bang-bang / trapezoid profile of its slowest joint); ``time_states`` any dense path
(``q'`` and ``q''`` by finite differences along the chord length), for the optimiser's spline.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..robots.motion import densify

BISECTIONS = 60


@njit(cache=True, inline="always")
def _u_range(dq, ddq, x, amax):  # pragma: no cover
    """``(lo, hi)`` of the admissible u at x (``lo > hi``: none)."""
    lo, hi = -1e300, 1e300
    for j in range(dq.shape[0]):
        c = ddq[j] * x
        if abs(dq[j]) < 1e-12:
            if abs(c) > amax[j]:
                return 1.0, -1.0
            continue
        a = (-amax[j] - c) / dq[j]
        b = (amax[j] - c) / dq[j]
        if a > b:
            a, b = b, a
        lo = max(lo, a)
        hi = min(hi, b)
    return lo, hi


@njit(cache=True, inline="always")
def _step_ok(dq, ddq, x, ds, k_next, amax):  # pragma: no cover
    """Some admissible u at x reaches ``x + 2 ds u`` in ``[0, k_next]``."""
    lo, hi = _u_range(dq, ddq, x, amax)
    lo = max(lo, -x / (2 * ds))
    hi = min(hi, (k_next - x) / (2 * ds))
    return lo <= hi + 1e-12


@njit(cache=True)
def _topp(s, dq, ddq, stop, vmax, amax):  # pragma: no cover
    N = s.shape[0]
    xv = np.empty(N)
    for i in range(N):
        m = 1e300
        for j in range(dq.shape[1]):
            if abs(dq[i, j]) > 1e-12:
                m = min(m, (vmax[j] / abs(dq[i, j])) ** 2)
        xv[i] = 0.0 if stop[i] else m
    K = np.zeros(N)
    for i in range(N - 2, -1, -1):
        ds = s[i + 1] - s[i]
        if ds <= 0.0:
            K[i] = min(K[i + 1], xv[i])
            continue
        if _step_ok(dq[i], ddq[i], xv[i], ds, K[i + 1], amax):
            K[i] = xv[i]
            continue
        lo, hi = 0.0, xv[i]
        if hi > 1e12:
            hi = 1e12
        for _ in range(BISECTIONS):
            mid = 0.5 * (lo + hi)
            if _step_ok(dq[i], ddq[i], mid, ds, K[i + 1], amax):
                lo = mid
            else:
                hi = mid
        K[i] = lo
    x = np.zeros(N)
    for i in range(N - 1):
        ds = s[i + 1] - s[i]
        if ds <= 0.0:
            x[i + 1] = min(x[i], K[i + 1])
            continue
        lo, hi = _u_range(dq[i], ddq[i], x[i], amax)
        u = min(hi, (K[i + 1] - x[i]) / (2 * ds))
        x[i + 1] = min(max(x[i] + 2 * ds * u, 0.0), K[i + 1])
    t = np.zeros(N)
    for i in range(N - 1):
        ds = s[i + 1] - s[i]
        den = math.sqrt(x[i]) + math.sqrt(x[i + 1])
        if ds <= 0.0:
            t[i + 1] = t[i]
        elif den > 1e-12:
            t[i + 1] = t[i] + 2 * ds / den
        else:  # both ends at rest on a nonzero interval (cannot happen on a controllable path): slowest joint
            t[i + 1] = t[i] + 1e3
    return t


def time_polyline(path: np.ndarray, velocity: np.ndarray, acceleration: np.ndarray, max_step: float):
    """``path (K, dof)`` -> ``(states (M, dof), times (M,))``: states at most ``max_step`` rad apart
    (every edge cut into at least 4), timed time-optimally with rest at every vertex."""
    path = np.asarray(path, np.float64)
    if len(path) > 1:  # repeated waypoints: no edge to time
        path = path[np.concatenate([[True], np.linalg.norm(np.diff(path, axis=0), axis=1) > 1e-12])]
    if len(path) < 2:
        return path.copy(), np.zeros(len(path))
    parts, dqs, stops, ss = [], [], [], []
    s0 = 0.0
    for k in range(len(path) - 1):
        d = path[k + 1] - path[k]
        L = float(np.linalg.norm(d))
        n = max(4, int(np.ceil(L / max_step)))
        u = np.arange(n + 1 if k == len(path) - 2 else n) / n
        parts.append(path[k] + u[:, None] * d)
        dqs.append(np.broadcast_to(d / max(L, 1e-12), (len(u), len(d))))
        st = np.zeros(len(u), bool)
        st[0] = True
        stops.append(st)
        ss.append(s0 + u * L)
        s0 += L
    states = np.concatenate(parts)
    stop = np.concatenate(stops)
    stop[-1] = True
    dq = np.ascontiguousarray(np.concatenate(dqs))
    t = _topp(np.concatenate(ss), dq, np.zeros_like(dq), stop, _f64(velocity), _f64(acceleration))
    return states, t


def time_states(states: np.ndarray, velocity: np.ndarray, acceleration: np.ndarray, max_step: float):
    """A smooth path given by dense ``states (M, dof)`` (consecutive states at most ``max_step`` apart
    after densifying) -> ``(states, times)``, time-optimal, at rest at both ends."""
    w, _ = densify(np.asarray(states, np.float64), max_step)
    if len(w) < 3:
        return time_polyline(w, velocity, acceleration, max_step)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(w, axis=0), axis=1))])
    keep = np.concatenate([[True], np.diff(s) > 1e-12])
    w, s = w[keep], s[keep]
    if len(w) < 3:
        return time_polyline(w, velocity, acceleration, max_step)
    dq = np.gradient(w, s, axis=0)
    ddq = np.gradient(dq, s, axis=0)
    stop = np.zeros(len(w), bool)
    stop[0] = stop[-1] = True
    vmax, amax = _f64(velocity), _f64(acceleration)
    t = _topp(s, np.ascontiguousarray(dq), np.ascontiguousarray(ddq), stop, vmax, amax)
    # the finite-difference q' and q'' and the zero-order hold leave the samples' own speeds and
    # accelerations up to ~1 % above the limits: slowed uniformly until they are within them
    return w, t * _excess(w, t, vmax, amax)


def _excess(w: np.ndarray, t: np.ndarray, vmax: np.ndarray, amax: np.ndarray) -> float:
    """The uniform slow-down (>= 1) that brings the finite-difference speeds and accelerations of the timed
    samples within the limits (speeds scale with 1/k, accelerations with 1/k^2)."""
    dt = np.diff(t)
    ok = dt > 0
    if ok.sum() < 2:
        return 1.0
    vel = np.diff(w, axis=0)[ok] / dt[ok, None]
    tm = 0.5 * (t[1:] + t[:-1])[ok]
    acc = np.diff(vel, axis=0) / np.maximum(np.diff(tm), 1e-12)[:, None]
    kv = float((np.abs(vel) / vmax).max())
    ka = float((np.abs(acc) / amax).max()) if len(acc) else 0.0
    return max(1.0, kv, math.sqrt(ka))


def _f64(a) -> np.ndarray:
    return np.ascontiguousarray(np.asarray(a, np.float64))
