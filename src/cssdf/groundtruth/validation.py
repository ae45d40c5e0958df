"""Adversarial validation of the oracle: look for configurations that beat its answer.

For a sample (q, p) with oracle distance d, configurations are drawn uniformly in the ball of radius
|d| around q (plus local projections started from the most promising of them). Outside a collision,
any colliding configuration found at distance r < d proves an overestimate of d - r; inside, any free
configuration found proves an overestimate of |d| - r. Overestimates are the unsafe error.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from ._kernels import TOL, norm_diff, polish, touch
from .brute_force import min_h as _min_h
from .oracle import Oracle, unit_ball


@njit(parallel=True, cache=True)
def _project_from(q0, starts, spheres, kr, p, iters, out_d):  # pragma: no cover
    J = q0.shape[0]
    for m in prange(starts.shape[0]):
        tmp = np.empty(J)
        if touch(q0, starts[m], kr, spheres[m], -1, p, iters, tmp) < TOL:
            polish(q0, tmp, kr, spheres[m], -1, p, iters)
            out_d[m] = norm_diff(tmp, q0)
        else:
            out_d[m] = np.inf


def _ball(q0: np.ndarray, radius: float, n: int, rng: np.random.Generator) -> np.ndarray:
    return q0 + radius * unit_ball(rng, n, len(q0))


@dataclass(frozen=True)
class AdversarialReport:
    d: np.ndarray  # (M,) oracle d_c
    overestimate: np.ndarray  # (M,) >= 0: how much nearer a contradicting configuration was found

    def rate(self, tol: float = 0.01) -> float:
        return float((self.overestimate > tol).mean())

    def summary(self) -> str:
        o = self.overestimate
        return (
            f"{len(o)} pairs: overestimate > 0.01 rad in {100 * self.rate(0.01):.2f} %, > 0.001 rad in "
            f"{100 * self.rate(0.001):.2f} %; max {o.max():.4f} rad, mean {o.mean():.5f} rad"
        )


def adversarial_point_check(
    oracle: Oracle, q: np.ndarray, p: np.ndarray, samples: int = 10000, seed: int = 0, projections: int = 64
) -> AdversarialReport:
    """``q (M, dof)``, ``p (M, 3)`` paired; checks ``d_c`` (the point term) of each pair."""
    rng = np.random.default_rng(seed)
    p3 = oracle._points3(p)
    d, _, _ = oracle.point_distance(q, p3)
    over = np.zeros(len(q))
    h = np.empty(samples)
    s = np.empty(samples, np.int64)
    for m in range(len(q)):
        if abs(d[m]) >= oracle.cap:
            radius = 3.0  # "unreachable": search a wide ball for any contact
        else:
            radius = abs(d[m])
        Q = _ball(q[m], radius, samples, rng)
        _min_h(Q, oracle.kr, p3[m], h, s)
        r = np.linalg.norm(Q - q[m], axis=1)
        if d[m] > 0:
            hit = h < 0
            if hit.any():
                over[m] = max(over[m], d[m] - r[hit].min() if d[m] < oracle.cap else oracle.cap)
            # local projections from the samples nearest to contact (by h per unit of lever)
            pick = np.argsort(h / oracle.bounds.lip[s])[:projections]
            out = np.empty(len(pick))
            _project_from(
                q[m].astype(np.float64),
                np.ascontiguousarray(Q[pick]),
                s[pick],
                oracle.kr,
                p3[m],
                oracle.config.iterations,
                out,
            )
            if np.isfinite(out).any():
                best = out.min()
                ref = d[m] if d[m] < oracle.cap else np.inf
                if best < ref:
                    over[m] = max(over[m], (ref - best) if np.isfinite(ref) else oracle.cap)
        elif d[m] < 0:
            free = h >= 0
            if free.any():
                over[m] = max(over[m], -d[m] - r[free].min())
    return AdversarialReport(d=d, overestimate=over)
