"""The exact C-space distance oracle (paper eq. 1-4 on the sphere model).

``Oracle(robot)`` compiles the robot into kernel arrays once; its methods label paired samples
``(q_m, p_m)``. ``cspace_distance`` and ``self_distance`` are the public, batched, torch/numpy
entry points.

Definitions and decisions:
- The C-space is R^dof with the Euclidean norm (no angle wrap-around); ``Q_c^p`` is where some sphere
  strictly contains p; ``Q^c`` is self-collision (checked sphere pairs) or outside the joint limits.
- Unreachable points (and virtual points, outside the extended workspace) get ``d_c = +cap`` and a zero
  gradient; a point inside a sphere fixed to the base, or held by the root link's spheres at every
  root-joint angle (``everywhere.root_sweep_arrays``), collides in every configuration: ``-cap``.
  ``cap`` (``robot.cspace.cap``) is the diagonal of the extended joint box (larger than any distance
  inside it).
- A collision whose free search verifies no configuration (status 4) is labelled NaN and reported
  (``failed_searches``; a warning from the public functions, a count in a dataset's manifest):
  ``-cap`` only ever means that no free configuration exists.
- Every reported boundary configuration is a converged contact (|h| < 1e-4 m) or a verified free
  configuration, so outside a collision the answer is an upper bound of the true distance; missing
  the global minimum shows up as an overestimate, which the tests hunt for adversarially.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import torch

from .._arrays import as_configurations, as_points
from ..errors import InvalidInputError, OracleSearchWarning
from ..robots.kinematic_arrays import KinematicArrays
from ..robots.robot import Robot
from . import _drivers
from .bounds import kinematic_bounds
from .everywhere import root_sweep_arrays


# What the oracle's kernels read (``kr``): the float64 ``KinematicArrays`` fields, then the root link's
# spheres about the root joint (``sweep_*``: ``everywhere.root_sweep_arrays``), to find points they hold
# at every root angle, where no free configuration exists. Flat: parallel loops take no nested tuples.
OracleArrays = NamedTuple(
    "OracleArrays",
    [
        *((name, np.ndarray) for name in KinematicArrays._fields),
        *((f"sweep_{name}", np.ndarray) for name in ("origin", "axis", "e1", "rho", "z", "radius", "phase")),
    ],
)


def oracle_arrays(robot) -> OracleArrays:
    return OracleArrays(*KinematicArrays.from_robot(robot, np.float64), *root_sweep_arrays(robot))


@dataclass(frozen=True)
class OracleConfig:
    """Search effort of the oracle. The defaults were chosen by measurement (docs/groundtruth.md,
    "Search effort"); ``results/oracle_validation.md`` checks them with and without a spatial hash."""

    iterations: int = 20
    perturbations: tuple[float, ...] = (0.2, 0.5, 1.0)  # rad (per-joint std) of extra starts
    hashed_perturbations: tuple[float, ...] = (0.5,)  # the same with a spatial hash (its hits are starts too)
    ball_samples: int = 1024  # configurations drawn in the ball of the best radius (globalisation), point term
    hashed_ball_samples: int = 128  # the same with a spatial hash, whose hits start projections too (measured: enough)
    self_ball_samples: int = 0  # the same for the self term (measured: draws found nothing nearer, so none by default)
    self_perturbations: int = 0  # how many of ``perturbations`` also start the self term's projections
    retry_ball_samples: int = 4096  # a sample with no contact found for its point is retried with this many
    free_perturbations: tuple[float, ...] = (
        0.2,
        0.5,
        1.0,
    )  # rad: extra starts of the free projection, p inside a sphere
    seed: int = 0


def unit_ball(rng: np.random.Generator, n: int, dim: int) -> np.ndarray:
    """``(n, dim)`` points uniform in the unit ball."""
    u = rng.standard_normal((n, dim))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return u * rng.random(n)[:, None] ** (1.0 / dim)


def composite(d_s: np.ndarray, d_c: np.ndarray) -> np.ndarray:
    """Eq. 3: bool mask, True where the self term decides (max if both negative, else min)."""
    both = (d_s < 0) & (d_c < 0)
    return np.where(both, d_s >= d_c, d_s <= d_c)


class Oracle:
    def __init__(self, robot: Robot, config: OracleConfig | None = None, spatial_hash=None) -> None:
        self.robot = robot
        self.config = config or OracleConfig()
        self.kr = oracle_arrays(robot)
        self.bounds = kinematic_bounds(robot)
        self.cap = robot.cspace.cap
        self.lo, self.hi = robot.lower.double().numpy(), robot.upper.double().numpy()
        rng = np.random.default_rng(self.config.seed)
        self._plain_pert = self._perturbations(rng, self.config.perturbations)
        # one draw for both ball sizes (a prefix of i.i.d. uniform draws is uniform): set_hash picks
        self._ball = unit_ball(
            rng,
            max(self.config.ball_samples, self.config.hashed_ball_samples, self.config.self_ball_samples),
            robot.dof,
        )
        self.self_ball = self._ball[: self.config.self_ball_samples]
        self.wide_ball = unit_ball(rng, self.config.retry_ball_samples, robot.dof)
        self.self_pert = np.ascontiguousarray(self._plain_pert[: self.config.self_perturbations])
        # drawn last, so the other draws do not depend on them
        self.free_pert = self._perturbations(rng, self.config.free_perturbations)
        self._hashed_pert = self._perturbations(rng, self.config.hashed_perturbations)
        self.pairs = robot.self_collision_pairs.numpy().astype(np.int64).reshape(-1, 2)
        self.set_hash(spatial_hash)

    def set_hash(self, spatial_hash) -> None:
        S, J = self.robot.num_spheres, self.robot.dof
        if spatial_hash is None:
            grid = (np.zeros(3), 1.0, np.zeros(3, dtype=np.int64))
            self.hash_ = (grid, np.zeros(1, np.int64), np.zeros(0, np.int32), np.zeros((0, J)), np.zeros((0, S, 3)))
            self.ball = self._ball[: self.config.ball_samples]
            self.pert = self._plain_pert
        else:
            self.hash_ = spatial_hash.kernel_arrays()
            self.ball = self._ball[: self.config.hashed_ball_samples]
            self.pert = self._hashed_pert
        self.perts = (self.pert, self.free_pert)

    def _perturbations(self, rng: np.random.Generator, stds: tuple[float, ...]) -> np.ndarray:
        """``(len(stds), dof)`` Gaussian start offsets, one row per standard deviation (rad)."""
        dof = self.robot.dof
        return np.stack([s * rng.standard_normal(dof) for s in stds]) if stds else np.zeros((0, dof))

    def _points3(self, p: np.ndarray) -> np.ndarray:
        if p.shape[1] == 2:
            p = np.concatenate([p, np.zeros((len(p), 1))], 1)
        return np.ascontiguousarray(p, dtype=np.float64)

    def point_distance(self, q: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Paired ``d_c(p_m, q_m)``: ``q (M, dof)``, ``p (M, dim)`` -> ``d (M,)``, ``q_b (M, dof)``, status."""
        d, qb, st = self._with_retry(self._point_distance, q, self._points3(p))
        return _unknown_to_nan(d, st), qb, st

    def _point_distance(self, q, p3, ball):
        M = len(q)
        d, qb, st = np.empty(M), np.empty((M, self.robot.dof)), np.empty(M, np.int64)
        b = self.bounds
        _drivers.point_distance(
            q,
            p3,
            np.full(M, self.cap),
            self.kr,
            b.lip,
            b.reach,
            b.root,
            self.perts,
            ball,
            self.hash_,
            self.config.iterations,
            self.cap,
            d,
            qb,
            st,
        )
        return d, qb, st

    def _with_retry(self, fn, q, p3):
        """Run ``fn``; samples whose point got no contact (status 4) run again with the wide ball."""
        q = np.ascontiguousarray(q, dtype=np.float64)
        d, qb, st = fn(q, p3, self.ball)
        redo = np.flatnonzero(st == _drivers.FAILED)
        if len(redo):
            d2, qb2, st2 = fn(np.ascontiguousarray(q[redo]), np.ascontiguousarray(p3[redo]), self.wide_ball)
            d[redo], qb[redo], st[redo] = d2, qb2, st2
        return d, qb, st

    def self_distance(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``d_s(q_m)``: ``q (M, dof)`` -> ``d (M,)``, ``q_b (M, dof)``, status."""
        q = np.ascontiguousarray(q, dtype=np.float64)
        M = len(q)
        d, qb, st = np.empty(M), np.empty((M, self.robot.dof)), np.empty(M, np.int64)
        pairs = self.pairs if len(self.pairs) else np.zeros((0, 2), np.int64)
        _drivers.self_distance(
            q,
            self.kr,
            pairs,
            self.bounds.pair_lip,
            self.lo,
            self.hi,
            self.self_pert,
            self.self_ball,
            self.hash_,
            self.config.iterations,
            self.cap,
            d,
            qb,
            st,
        )
        return _unknown_to_nan(d, st), qb, st

    def composite(self, q: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Eq. 3 for paired samples, computing only what decides each: ``d, grad, q_b, status``."""
        q = np.ascontiguousarray(q, dtype=np.float64)
        p3 = self._points3(p)
        d, qb, st = self._with_retry(self._composite, q, p3)
        below = np.flatnonzero(st >= 5)
        if len(below):
            # d_s decided but no contact with p was found: only a contact nearer than d_s can change d
            dc, qc, stc = np.empty(len(below)), np.empty((len(below), self.robot.dof)), np.empty(len(below), np.int64)
            b = self.bounds
            _drivers.point_distance(
                np.ascontiguousarray(q[below]),
                np.ascontiguousarray(p3[below]),
                np.ascontiguousarray(d[below]),
                self.kr,
                b.lip,
                b.reach,
                b.root,
                self.perts,
                self.wide_ball,
                self.hash_,
                self.config.iterations,
                self.cap,
                dc,
                qc,
                stc,
            )
            found = dc < d[below]
            d[below[found]], qb[below[found]] = dc[found], qc[found]
            st[below] = np.where(found, 0, st[below] - 5)
        d = _unknown_to_nan(d, st)
        return d, gradient(q, qb, d, self.cap), qb, st

    def _composite(self, q, p3, ball):
        M = len(q)
        d, qb, st = np.empty(M), np.empty((M, self.robot.dof)), np.empty(M, np.int64)
        b = self.bounds
        pairs = self.pairs if len(self.pairs) else np.zeros((0, 2), np.int64)
        _drivers.composite_distance(
            q,
            p3,
            self.kr,
            b.lip,
            b.reach,
            b.root,
            pairs,
            b.pair_lip,
            self.lo,
            self.hi,
            self.perts,
            self.self_pert,
            ball,
            self.self_ball,
            self.hash_,
            self.config.iterations,
            self.cap,
            d,
            qb,
            st,
        )
        return d, qb, st


def _unknown_to_nan(d: np.ndarray, st: np.ndarray) -> np.ndarray:
    """A collision whose free search verified nothing (status FAILED, ``-cap`` from the kernels) has no
    known distance: NaN, never ``-cap`` (which means: no free configuration exists)."""
    d[(st == _drivers.FAILED) & (d < 0)] = np.nan
    return d


def failed_searches(d) -> int:
    """How many answers are NaN: collisions whose free search verified no configuration."""
    return int(np.isnan(np.asarray(d)).sum())


def _warn_failed(d: np.ndarray, what: str) -> None:
    n = failed_searches(d)
    if n:
        warnings.warn(
            f"{what}: {n} of {d.size} samples are NaN (colliding, but the search verified no free "
            "configuration: the distance is unknown, not -cap)",
            OracleSearchWarning,
            stacklevel=3,
        )


def gradient(q: np.ndarray, qb: np.ndarray, d: np.ndarray, cap: float) -> np.ndarray:
    """Eq. truth-gen: ``(q - q_b) / d`` (unit length); zero where no boundary exists (|d| = cap)."""
    safe = (np.abs(d) > 1e-12) & (np.abs(d) < cap)  # NaN (unknown): False, a zero gradient
    return np.where(safe[:, None], (q - qb) / np.where(safe, d, 1.0)[:, None], 0.0)


_ORACLES: dict[int, Oracle] = {}


def oracle_for(robot: Robot) -> Oracle:
    key = id(robot)
    if key not in _ORACLES or _ORACLES[key].robot is not robot:
        _ORACLES[key] = Oracle(robot)
    return _ORACLES[key]


def cspace_distance(robot: Robot, q: Any, points: Any, include_self: bool = True, oracle: Oracle | None = None):
    """Exact distance of every configuration to every point's collision set.

    ``q: (B, dof)`` (or ``(dof,)``), ``points: (N, dim)`` -> ``d (B, N)``, ``grad (B, N, dof)``,
    ``q_boundary (B, N, dof)``. With ``include_self`` (default) ``d`` is the composite of eq. 3 (self
    collision and joint limits included, what the field learns); without it, ``d_c`` alone.
    """
    qt, kind = as_configurations(q, robot.dof)
    pt, _ = as_points(points, robot.workspace_dim)
    orc = oracle or oracle_for(robot)
    qn, pn = qt.double().numpy(), pt.double().numpy()
    B, N = len(qn), len(pn)
    if N == 0:
        raise InvalidInputError("points is empty: use self_distance for the self-collision term alone")
    Q = np.repeat(qn, N, 0)
    P = np.tile(pn, (B, 1))
    if include_self:
        d, grad, qb, _ = orc.composite(Q, P)
    else:
        d, qb, _ = orc.point_distance(Q, P)
        grad = gradient(Q, qb, d, orc.cap)
    _warn_failed(d, "cspace_distance")
    dtype = qt.dtype
    out = [torch.as_tensor(a, dtype=dtype) for a in (d.reshape(B, N), grad.reshape(B, N, -1), qb.reshape(B, N, -1))]
    return tuple(kind.out(o) for o in out)


def self_distance(robot: Robot, q: Any, oracle: Oracle | None = None):
    """Exact ``d_s(q)`` (eq. 1): ``q: (B, dof)`` -> ``d (B,)``, ``grad (B, dof)``."""
    qt, kind = as_configurations(q, robot.dof)
    orc = oracle or oracle_for(robot)
    qn = qt.double().numpy()
    d, qb, _ = orc.self_distance(qn)
    _warn_failed(d, "self_distance")
    grad = gradient(qn, qb, d, orc.cap)
    return kind.out(torch.as_tensor(d, dtype=qt.dtype)), kind.out(torch.as_tensor(grad, dtype=qt.dtype))
