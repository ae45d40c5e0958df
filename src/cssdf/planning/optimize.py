"""The paper's spatio-temporal trajectory optimisation (§III-D, eq. chap4-planing) with the safety
penalty ``M_s`` (eq. safety_penalty) from the field's values and gradients.

Variables: the interior control points and ``log T`` (durations stay positive); the end points are the
start and goal, the end velocities fixed (``v_start``, ``v_end``). Objective, each term named as in the paper:
  ``smooth * int |a|^2 + time * sum T + time_reg * sum (T_i - T_{i-1})^2 + length * sum |q_{i+1} - q_i|
  + safety * M_s``  plus quadratic penalties that keep the spline inside the joint box and the
velocity / acceleration limits (``limits`` weight; the returned trajectory meets the limits exactly by
a final uniform time scaling, planning/spline.py ``time_scale``). Solved by L-BFGS-B (scipy).

Decisions, and why:
- ``M_s`` is summed over ``samples_per_segment`` states of every segment (the paper sums over control
  points); a collision between two control points is then penalised too, and the verified output needs
  the whole motion free.
- The penalty is applied to ``x = phi - margin``: ``a exp(-alpha x)`` for ``x >= 0`` and
  ``exp(-x / d0) - 1 + a`` below, with ``a = 1 / (alpha d0)`` so that the two pieces meet with the same
  value and slope (the paper's pieces as printed do not meet; ours is C1).
- Field queries are truncated at ``margin + reach`` (``reach = 4 / alpha``: there the penalty is
  ``e^-4`` of its value at the margin): a state farther than that costs the field only its bound, and
  the penalty treats it as at the truncation, gradient 0.
- The field is asked at most ``linearisations`` times, not at every evaluation: once at the start
  (one batched call at every sample), then again after an iteration that left some sample more than
  ``reach / 2`` from where it was asked, at the samples more than ``REASK * reach`` (a quarter) from
  their expansion points only (planning/objective.py): within that the expansion's error is second
  order, and a re-linearisation's network rows drop by about two thirds. In between, ``phi`` is its
  expansion about those answers
  (planning/objective.py, ``SplineObjective.expansion``: first order below the truncation, the 1-Lipschitz bound
  ``phi0 - |x - x0|`` at it). A field call costs 10-25 ms near a shelf; asking at every evaluation
  (~40 calls) made the field 90 % of the optimiser's time. The expansion is wrong far from its point;
  the re-linearisations and the verification of the output (planning/verify.py) answer for it.
- The objective and its gradient are one compiled kernel with a hand-written adjoint
  (planning/objective.py): per-operation cost is all an evaluation this small pays (~10 ms in torch).
"""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass, fields

import numpy as np
from scipy.optimize import minimize

from .._io import read_yaml_mapping
from ..errors import InvalidInputError
from . import spline
from .objective import SplineObjective, knot_accelerations, penalty  # noqa: F401  (penalty: re-exported, its tests import it here)


@dataclass(frozen=True)
class OptimizerConfig:
    smooth: float = 1e-3
    time: float = 0.05
    time_reg: float = 0.1
    length: float = 1.0
    safety: float = 2.0
    limits: float = 100.0
    alpha: float = 60.0  # 1/rad: decay of the penalty outside the margin
    d0: float = 0.01  # rad: growth scale of the penalty inside the margin
    samples_per_segment: int = 4
    segment_length: float = 0.4  # rad: control points at most this far apart along the initial path
    max_segments: int = 16
    max_iterations: int = 25
    linearisations: int = 4  # field calls per optimisation at most (module doc)

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or v < 0:
                raise InvalidInputError(f"OptimizerConfig.{f.name} must be a finite number >= 0, got {v!r}")
        if (
            self.alpha <= 0
            or self.d0 <= 0
            or self.segment_length <= 0
            or self.samples_per_segment < 1
            or self.max_segments < 1
            or self.linearisations < 1
        ):
            raise InvalidInputError(
                "OptimizerConfig: alpha, d0, segment_length must be > 0; "
                "samples_per_segment, max_segments, linearisations >= 1"
            )

    @classmethod
    def from_dict(cls, d: dict) -> "OptimizerConfig":
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise InvalidInputError(f"OptimizerConfig: unknown keys {unknown}; valid: {sorted(known)}")
        return cls(**d)

    @classmethod
    def from_yaml(cls, path: str | os.PathLike) -> "OptimizerConfig":
        return cls.from_dict(read_yaml_mapping(path, "optimizer config"))

    def as_dict(self) -> dict:
        return asdict(self)

    @property
    def reach(self) -> float:
        return 4.0 / self.alpha


def initial_knots(path: np.ndarray, segment_length: float, max_segments: int) -> np.ndarray:
    """Control points on the polyline ``path (K, dof)``: its vertices, each edge cut into pieces of at
    most ``segment_length`` (fewer when the total would pass ``max_segments``)."""
    L = np.linalg.norm(np.diff(path, axis=0), axis=1)
    step = max(segment_length, L.sum() / max_segments)
    pieces = np.maximum(1, np.ceil(L / step).astype(int))
    out = [path[:1]]
    for i, k in enumerate(pieces):
        t = np.arange(1, k + 1)[:, None] / k
        out.append(path[i] + t * (path[i + 1] - path[i]))
    return np.concatenate(out)


def initial_durations(knots: np.ndarray, velocity: np.ndarray) -> np.ndarray:
    """Each segment at half the slowest joint's share of its velocity limit."""
    return np.maximum(np.max(np.abs(np.diff(knots, axis=0)) / (0.5 * velocity), axis=1), 0.05)


def optimize(
    path: np.ndarray,
    limits,
    config: OptimizerConfig,
    clearance=None,
    margin: float = 0.0,
    v_start: np.ndarray | None = None,
    v_end: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, dict]:
    """Optimise a trajectory initialised on ``path (K, dof)`` (start and goal its ends). ``clearance``:
    ``states (M, dof) -> (phi (M,), grad (M, dof))`` (the field, truncated), or None for the non-safe
    objective (``safety = 0``). Returns control points ``(n + 1, dof)``, durations ``(n,)`` scaled within
    the limits, and ``info`` (``iterations``, ``evaluations``, ``costs``, ``time_scale``, ``converged``)."""
    dof = path.shape[1]
    v_start = np.zeros(dof) if v_start is None else np.asarray(v_start, np.float64)
    v_end = np.zeros(dof) if v_end is None else np.asarray(v_end, np.float64)
    knots = initial_knots(path, config.segment_length, config.max_segments)
    if len(knots) < 3:  # one segment has no free control point: split it
        knots = np.stack([knots[0], 0.5 * (knots[0] + knots[-1]), knots[-1]])
    T0 = initial_durations(knots, limits.velocity)
    obj = SplineObjective(knots, limits, config, clearance, margin, v_start, v_end)
    x0 = np.concatenate([knots[1:-1].ravel(), np.log(T0)])
    n_inner = (len(knots) - 2) * dof
    eps = 1e-6
    bounds = [(lo + eps, hi - eps) for _ in range(len(knots) - 2) for lo, hi in zip(limits.lower, limits.upper)]
    bounds += [(np.log(1e-3), np.log(1e3))] * (len(knots) - 1)
    x0[:n_inner] = np.clip(x0[:n_inner], [b[0] for b in bounds[:n_inner]], [b[1] for b in bounds[:n_inner]])
    safe = clearance is not None and config.safety > 0

    def relinearise(xk) -> None:  # after an iteration, within one L-BFGS-B run (its curvature memory kept)
        if safe and obj.linearisations < config.linearisations and obj.moved(xk) > 0.5 * config.reach:
            obj.linearise(xk)

    if safe:
        obj.linearise(x0)
    res = minimize(
        obj,
        x0,
        jac=True,
        method="L-BFGS-B",
        bounds=bounds,
        callback=relinearise,
        options={"maxiter": int(config.max_iterations)},
    )
    x, nit, converged = res.x, int(res.nit), bool(res.success)
    q, T = obj.unpack(x)
    m, _, _ = knot_accelerations(q, T, v_start, v_end)
    k = spline.time_scale(q, m, T, limits.velocity, limits.acceleration)
    info = {
        "iterations": nit,
        "evaluations": obj.evaluations,
        "field_states": obj.asked,
        "field_calls": obj.linearisations,
        "converged": converged,
        "costs": obj.last_terms,
        "time_scale": k,
        "control_points": len(q),
    }
    return q, T * k, info
