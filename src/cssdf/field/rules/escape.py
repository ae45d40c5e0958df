"""Escape estimate of the point term where a sphere holds the point (docs/query.md, "Escape estimate").

Inside the robot the network is at its weakest (held-out Panda points a sphere holds, within the
joint limits: gradient similarity 0.69, against 0.97 for free points), and there the answer has a
geometric certificate of its own: any configuration ``q_f`` in which no sphere holds p gives
``d_c(q, p) >= -|q - q_f|``. the search below ``EscapeSolver`` looks for the nearest such ``q_f`` by SQP on the
projection problem; where it converges, the field answers ``min(-|q - q_f|, UB)`` (UB: culling.py's
certified upper bound) with the unit gradient towards ``q_f``, the value's derivative there. Where it
does not converge within the iterations the network answers as before.

One implementation (numba, CPU): the escape runs only for pairs a sphere holds, a handful per
configuration in practice, so the torch engine sends those pairs to it too, from any device.

The search (below ``EscapeSolver``): Compiled escape estimate of the point term for a point a sphere holds (escape.py).

From ``q0`` (p inside the robot's sphere model), sequential quadratic programming on the projection
problem ``min |q - q0|^2  s.t.  h_s(q) >= target`` for every moving sphere s, ``h_s = |p - c_s(q)| - r_s``,
inside the extended joint box: each step solves the linearised problem ``min |q_k + delta - q0|^2`` over
the spheres within NEAR and the box faces within one step (projected Gauss-Seidel on its dual,
``delta = q0 - q_k + A^T lam``, ``lam >= 0``; near convergence the active rows are solved exactly),
and caps the step. The search succeeds only when it converges (a step below CONVERGED) at an iterate
where no moving sphere holds p (``h_s >= accept``, a float32-safe margin above 0): that iterate is a
free configuration, so ``-|q0 - q*|`` is a certified lower bound of ``d_c``, and at a KKT point the
value's derivative is the unit vector ``(q* - q0) / |q* - q0|`` (envelope theorem), returned as the
gradient. Unconverged runs (cycles between active sets, deep points near the iteration limit) report
nothing, and the network answers.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import torch
from numba import njit

from ..._config import meta_section
from ...errors import InvalidInputError
from ...robots._fk_kernels import centre, fk_of, jacobians
from ...robots.kinematic_arrays import KinematicArrays
from .culling import GAP_TOL

TARGET = 2.0 * GAP_TOL  # m: the SQP aims this far outside every sphere ...
ACCEPT = GAP_TOL  # ... and an iterate counts as free at this gap (float32 centres err by < GAP_TOL / 10)


class EscapeParams(NamedTuple):
    """What the compiled search reads: ``iterations`` (0: off), ``step`` (rad), ``target`` / ``accept``
    (m) and the extended joint box ``lo, hi (dof,)`` it stays inside."""

    iterations: int
    step: float
    target: float
    accept: float
    lo: np.ndarray
    hi: np.ndarray


@dataclass(frozen=True)
class Escape:
    """``iterations``: SQP steps (0: off, the default); ``step``: the largest step, rad. A model's JSON
    holds the values chosen for it on validation data (``build/ship.py``)."""

    iterations: int = 0
    step: float = 0.6

    def __post_init__(self) -> None:
        if not (isinstance(self.iterations, int) and self.iterations >= 0) or not self.step > 0:
            raise InvalidInputError(f"escape needs iterations >= 0 (an int) and step > 0, got {self}")

    @classmethod
    def from_meta(cls, meta: dict) -> "Escape":
        doc = meta_section(
            meta, "escape", {"iterations": int, "step": (int, float)}, "iterations (int) and step (number)"
        )
        return cls(**doc) if doc else cls()

    def to_dict(self) -> dict:
        return {"iterations": self.iterations, "step": self.step}

    @property
    def on(self) -> bool:
        return self.iterations > 0

    def params(self, robot) -> EscapeParams:
        cs = robot.cspace
        return EscapeParams(
            int(self.iterations),
            float(self.step),
            float(TARGET),
            float(ACCEPT),
            cs.extended_lower.astype(np.float32),
            cs.extended_upper.astype(np.float32),
        )


class EscapeSolver:
    """The robot's kinematics in the kernel's layout, packed once; ``__call__`` for pairs."""

    def __init__(self, robot, moving: torch.Tensor) -> None:
        self.robot = robot
        self.kin = KinematicArrays.from_robot(robot, np.float32)
        self.moving = moving.cpu().numpy().astype(np.int64)
        self.radius = self.kin.radius[self.moving].copy()
        self.dof = robot.dof

    def __call__(
        self, q: torch.Tensor, points: torch.Tensor, escape: Escape
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``q (M, dof)``, ``points (M, dim)`` (p inside a sphere) -> ``estimate (M,)`` (<= d_c; -inf where
        the search did not converge), ``direction (M, dof)`` (unit, towards the free configuration; 0
        where not found) and ``found (M,)``, on the inputs' device."""
        M = q.shape[0]
        qn = np.ascontiguousarray(q.detach().cpu().numpy(), dtype=np.float32)
        pn = np.ascontiguousarray(points.detach().cpu().numpy(), dtype=np.float32)
        est, ok, direction = np.empty(M, np.float32), np.empty(M, np.bool_), np.empty((M, self.dof), np.float32)
        if M:
            escape_batch(qn, pn, self.kin, self.moving, self.radius, escape.params(self.robot), est, ok, direction)
        dev = q.device
        return torch.from_numpy(est).to(dev), torch.from_numpy(direction).to(dev), torch.from_numpy(ok).to(dev)


# ------------------------------------------------------------------ the search (numba)

GS_SWEEPS = 30  # at most, per step: the active set is a handful of spheres (adjacent ones nearly parallel)
# rad: a smaller step ends the search: a few float32 ulps of q (a looser stop makes the value jump
# where the count of steps changes)
CONVERGED = 1e-6
POLISH_FROM = 1e-3  # rad: steps shorter than this solve the active rows exactly (_polish); longer ones do not
NEAR = 0.1  # m: spheres whose gap is below this enter a step's linearised problem (the rest cannot bind)


@njit(cache=True)
def _gaps(q, p, kin, moving, radius_m, R, t, cm, Jm, h, G):  # pragma: no cover
    """At ``q``: ``h (S_m,)`` the gaps of the moving spheres and ``G (S_m, dof)`` their gradients."""
    fk_of(q, kin, R, t)
    for k in range(moving.shape[0]):
        centre(R, t, kin.body, kin.local, moving[k], cm[k])
    jacobians(cm, moving, kin.moves, R, t, kin.axis, kin.revolute, Jm)
    dim, J = p.shape[0], q.shape[0]
    n = np.zeros(3, dtype=np.float32)
    for s in range(moving.shape[0]):
        d2 = np.float32(0.0)
        for a in range(dim):
            n[a] = p[a] - cm[s, a]
            d2 += n[a] * n[a]
        dist = max(np.sqrt(d2), np.float32(1e-12))
        h[s] = dist - radius_m[s]
        for j in range(J):
            acc = np.float32(0.0)
            for a in range(dim):
                acc += n[a] * Jm[s, j, a]
            G[s, j] = -acc / dist  # grad h_s = -J_s^T n


@njit(cache=True)
def _step(q, q0, h, G, lo, hi, target, cap, exact, delta):  # pragma: no cover
    """The capped SQP step (module doc) into ``delta``; returns its length before the cap. Rows of the
    linearised problem ``A delta >= b``: the spheres within NEAR (the rest are left to the next step, if
    this one reaches them) and the faces of the joint box within one step (so that the fixed point is
    the box-constrained problem's KKT point, where the returned direction is the value's derivative)."""
    S, J = G.shape
    A = np.zeros((S + 2 * J, J))
    b = np.zeros(S + 2 * J)
    na = 0
    for s in range(S):
        if h[s] < target + NEAR:
            for j in range(J):
                A[na, j] = G[s, j]
            b[na] = target - h[s]
            na += 1
    for j in range(J):
        if q[j] - lo[j] < cap:  # q_j + delta_j >= lo_j
            A[na, j], b[na] = 1.0, lo[j] - q[j]
            na += 1
        if hi[j] - q[j] < cap:  # q_j + delta_j <= hi_j
            A[na, j], b[na] = -1.0, q[j] - hi[j]
            na += 1
    r = np.empty(J)
    for j in range(J):
        r[j] = q0[j] - q[j]
    H = np.zeros((na, na))
    c = np.zeros(na)
    for a in range(na):
        ar = 0.0
        for j in range(J):
            ar += A[a, j] * r[j]
        c[a] = b[a] - ar
        for k in range(a, na):
            acc = 0.0
            for j in range(J):
                acc += A[a, j] * A[k, j]
            H[a, k] = acc
            H[k, a] = acc
    lam = np.zeros(na)
    for _ in range(GS_SWEEPS):  # projected Gauss-Seidel on the dual: delta = r + A^T lam, lam >= 0
        change = 0.0
        for a in range(na):
            if H[a, a] <= 1e-18:
                continue
            acc = 0.0
            for k in range(na):
                acc += H[a, k] * lam[k]
            new = max(0.0, lam[a] + (c[a] - acc) / H[a, a])
            change = max(change, abs(new - lam[a]) * np.sqrt(H[a, a]))
            lam[a] = new
        if change < 1e-9:
            break
    if exact:
        _polish(H, c, lam)
    length = 0.0
    for j in range(J):
        v = r[j]
        for a in range(na):
            v += lam[a] * A[a, j]
        delta[j] = v
        length += v * v
    length = np.sqrt(length)
    if length > cap:
        for j in range(J):
            delta[j] *= cap / length
    return length


@njit(cache=True)
def _polish(H, c, lam):  # pragma: no cover
    """Gauss-Seidel finds the active rows but converges slowly where adjacent spheres' rows are nearly
    parallel (its fixed point would miss the target gap). From its active set, an active-set method on
    the dual: solve the active rows exactly, drop the most negative multiplier or add the most violated
    row, until optimal (lam >= 0, every other row satisfied); keeps Gauss-Seidel's answer otherwise."""
    n = lam.shape[0]
    on = lam > 0
    trial = np.zeros(n)
    for _ in range(2 * n + 2):
        idx = np.flatnonzero(on)
        m = idx.shape[0]
        trial[:] = 0.0
        if m:
            Hs = np.empty((m, m))
            cs = np.empty(m)
            for a in range(m):
                cs[a] = c[idx[a]]
                for k in range(m):
                    Hs[a, k] = H[idx[a], idx[k]]
            if abs(np.linalg.det(Hs)) < 1e-18:
                return
            sol = np.linalg.solve(Hs, cs)
            worst, arg = 0.0, -1
            for a in range(m):
                if sol[a] < worst:
                    worst, arg = sol[a], idx[a]
            if arg >= 0:
                on[arg] = False
                continue
            for a in range(m):
                trial[idx[a]] = sol[a]
        worst, arg = 1e-10, -1
        for a in range(n):
            if not on[a]:
                acc = 0.0
                for k in range(n):
                    acc += H[a, k] * trial[k]
                if c[a] - acc > worst:  # that row would be violated
                    worst, arg = c[a] - acc, a
        if arg < 0:
            lam[:] = trial
            return
        on[arg] = True


@njit(cache=True, inline="always")
def _distance(q, q0):  # pragma: no cover
    d2 = 0.0
    for j in range(q.shape[0]):
        d2 += (np.float64(q[j]) - q0[j]) ** 2
    return np.sqrt(d2)


@njit(cache=True)
def escape_one(q0, p, kin, moving, radius_m, esc, direction):  # pragma: no cover
    """``(estimate, escaped)`` for one pair; ``direction (dof,)`` := the unit vector q0 -> the returned
    free configuration (zeros when none was found: then the estimate is -inf). ``moving``: the moving
    spheres' indices, ``radius_m`` their radii; ``esc`` an ``EscapeParams``."""
    iterations, cap, target, accept, lo, hi = esc.iterations, esc.step, esc.target, esc.accept, esc.lo, esc.hi
    J, S = q0.shape[0], moving.shape[0]
    R = np.empty((J, 3, 3), dtype=np.float32)
    t = np.empty((J, 3), dtype=np.float32)
    cm = np.empty((S, 3), dtype=np.float32)
    Jm = np.empty((S, J, 3), dtype=np.float32)
    h = np.empty(S, dtype=np.float32)
    G = np.empty((S, J), dtype=np.float32)
    q = q0.copy()
    delta = np.empty(J)
    length = np.inf
    for j in range(J):
        direction[j] = 0.0
    for k in range(iterations + 1):
        _gaps(q, p, kin, moving, radius_m, R, t, cm, Jm, h, G)
        free = k > 0
        for s in range(S):
            if h[s] < accept:
                free = False
        if k == iterations:
            break
        length = _step(q, q0, h, G, lo, hi, target, cap, length < POLISH_FROM, delta)
        if free and length < CONVERGED:
            # converged to a KKT point of the projection: there the unit vector is the value's derivative
            # (an unconverged free iterate would still bound d_c, but with a gradient that is not its own)
            dist = _distance(q, q0)
            if dist == 0:
                break
            for j in range(J):
                direction[j] = (q[j] - q0[j]) / dist
            return np.float32(-dist), True
        for j in range(J):
            q[j] = min(max(q[j] + delta[j], lo[j]), hi[j])
    return np.float32(-np.inf), False


@njit(cache=True, nogil=True)
def escape_batch(q0, p, kin, moving, radius_m, esc, est, ok, direction):  # pragma: no cover
    """``escape_one`` for the pairs ``q0 (M, dof)``, ``p (M, dim)``."""
    for m in range(q0.shape[0]):
        est[m], ok[m] = escape_one(q0[m], p[m], kin, moving, radius_m, esc, direction[m])


@njit(cache=True, inline="always")
def escaped(q, p, mix, ub, kin, moving, radius_m, esc, direction):  # pragma: no cover
    """``mix``, or the escape estimate where a sphere holds p (UB < 0) and a free configuration was
    found; ``esc.iterations`` 0: off. Returns the value and whether the escape gave it."""
    if esc.iterations <= 0 or not ub < 0:
        return mix, False
    est, found = escape_one(q, p, kin, moving, radius_m, esc, direction)
    return (est, True) if found else (mix, False)


@njit(cache=True, inline="always")
def keep_extremes(i, v, direction, ext_v, ext_i, ext_dir):  # pragma: no cover
    """Pair i's escape direction, if its value is the smallest or the largest so far."""
    for k in range(2):
        if (v < ext_v[0]) if k == 0 else (v > ext_v[1]):
            ext_v[k], ext_i[k] = v, i
            ext_dir[k, :] = direction
