"""``cssdf.SafeMPC``: the paper's safe MPC (§III-D, eq. mpc_problem) on the field, solved by OSQP.

Model ``q_{k+1} = q_k + dt u_k``; cost ``sum_k (x_k - r_k)^T Q (x_k - r_k) + u_k^T R u_k`` over x_1..x_H;
``|u| <= u_max`` (URDF velocity limits), joint limits on x_1..x_H; and per k = 0..H-1 the linearised
barrier of the paper, ``grad phi(x_k)^T (x_{k+1} - x_k) >= dt (gamma - phi(x_k))``, with two decisions:

- **Linearisation points.** ``phi`` and ``grad phi`` come from one field call at the predicted states
  ``xbar_k`` (the previous solution shifted by one step, rolled forward from the measured state). At
  k = 0 that is the measured state itself, against the cloud just received: the row that keeps the
  robot safe now. For k >= 1, ``phi(x_k)`` is its first-order expansion about ``xbar_k``, so the row
  stays linear in u. H = 1 is the k = 0 row alone.
- **Moving obstacles.** The field does not know that the cloud moves. The controller estimates how fast
  the obstacles close in on it in C-space, ``rho`` (rad/s, >= 0): the drop of ``phi`` at the measured
  state from one step to the next that its own motion does not explain, smoothed; each row asks for
  ``rho`` more, as a time-varying barrier does (``phi_t <= -rho``). Without it, an obstacle moving at
  0.5 m/s pushes ``phi`` below ``gamma`` faster than the barrier lets the robot react. The margin also
  grows by ``rho * ANTICIPATION`` (0.1 s of closing) while they close in, so a fast obstacle is met
  farther out.
- **Gradient direction.** ``phi`` is a distance, ``|grad phi| = 1`` wherever it is differentiable; the rows
  use the network gradient's direction (unit length), which it gets right more often than its length.

The field's truncation (``max_distance``, default ``gamma + 0.3`` rad) answers far states at the
truncation with zero gradient: their rows are inactive (``0 >= gamma - tau`` holds). ``phi`` is
1-Lipschitz, so any truncation above ``gamma + dt |u_max|`` brings a row back before one step at the
speed limit could cross the margin (0.063 rad for the Panda at 100 Hz); the default keeps 0.3 rad
because the closing-speed estimate ``rho`` needs a few steps of answers below the truncation to build
up. Measured on the same 20 Panda runs at H = 1: ``gamma + 0.125`` made the step 1.6x cheaper (5.7 vs
9.1 ms) and turned 5 colliding runs into 7.

``voxel`` (m, default None): the cloud is voxel-downsampled to that size before the query
(scenes/voxel.py), a measured point per occupied voxel (docs/control.md).

Rows k >= 1 are softened by slacks (control/qp.py): only row 0 and the limits are hard. If OSQP does
not return a solution, the fallback (counted in ``last_info.fallbacks``) is the smallest
velocity that satisfies the k = 0 row within the velocity limits (``u = g s / |g|^2``, scaled into the
box), or zero when there is none.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from .._arrays import as_points, joint_vector
from ..errors import InvalidInputError, NonFiniteInputError, ShapeError
from ..planning.limits import motion_limits
from ..scenes.voxel import voxel_downsample, voxel_size
from .qp import SparseQP

RHO_SMOOTHING = 0.5  # weight of the newest closing-speed estimate
TRUNCATION_ABOVE = 0.3  # rad above gamma (module doc)
ANTICIPATION = 0.1  # s: the margin grows by rho * ANTICIPATION (rad) while obstacles close in


@dataclass
class MPCInfo:
    """What the last ``step`` did: ``status`` (OSQP's, or "fallback"), ``solve_s`` (QP), ``query_s``
    (field), ``active`` (safety rows at their bound, by k), ``phi`` (field at the measured state), ``index`` (its deciding point),
    ``rho`` (closing speed, rad/s), ``fallbacks`` (since ``reset``), ``steps``."""

    status: str = ""
    solve_s: float = 0.0
    query_s: float = 0.0
    active: list = field(default_factory=list)
    phi: float = math.nan
    index: int = -1  # the point deciding phi at the measured state (-1: the self term, -2: beyond the truncation)
    rho: float = 0.0
    fallbacks: int = 0
    steps: int = 0


def _check_matrix(M, n: int, name: str) -> np.ndarray:
    if M is None:
        return None
    a = np.asarray(M, dtype=np.float64)
    if a.ndim == 1:
        a = np.diag(a)
    if a.shape != (n, n) or not np.all(np.isfinite(a)):
        raise ShapeError(f"{name} must be a finite ({n}, {n}) matrix or ({n},) diagonal, got shape {a.shape}")
    return a


class SafeMPC:
    def __init__(self, field, horizon: int = 10, dt: float = 0.01, gamma: float = 0.05, Q=None, R=None, u_max=None,
                 max_distance: float | None = None, voxel: float | None = None) -> None:
        from ..field.distance_field import DistanceField

        if not isinstance(field, DistanceField):
            raise InvalidInputError(f"field must be a cssdf DistanceField, got {type(field).__name__}")
        if isinstance(horizon, bool) or not isinstance(horizon, int) or horizon < 1:
            raise InvalidInputError(f"horizon must be an int >= 1, got {horizon!r}")
        for name, v in (("dt", dt), ("gamma", gamma)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0 or (name == "dt" and v == 0):
                raise InvalidInputError(f"{name} must be a finite number {'> 0 (s)' if name == 'dt' else '>= 0 (rad)'}, got {v!r}")
        robot = field.robot
        n = robot.dof
        lim = motion_limits(robot)
        self.field, self.robot, self.n, self.H, self.dt, self.gamma = field, robot, n, horizon, float(dt), float(gamma)
        self.Q = _check_matrix(Q, n, "Q") if Q is not None else np.eye(n)
        self.R = _check_matrix(R, n, "R") if R is not None else 1e-3 * np.eye(n)
        um = lim.velocity if u_max is None else np.broadcast_to(np.asarray(u_max, np.float64), (n,)).copy()
        if not np.all(np.isfinite(um)) or np.any(um <= 0):
            raise InvalidInputError(f"u_max must be positive and finite, got {u_max!r}")
        self.u_max = um
        self.max_distance = float(max_distance) if max_distance is not None else self.gamma + TRUNCATION_ABOVE
        self.voxel = None if voxel is None else voxel_size(voxel)
        self._lower, self._upper = lim.lower, lim.upper
        self._qp = SparseQP(n, horizon, self.dt, self.Q, self.R, self.u_max, lim.lower, lim.upper)
        self.reset()

    def reset(self) -> None:
        self._u_prev: np.ndarray | None = None  # (H, n), the last solution
        self._last: tuple[np.ndarray, float, np.ndarray] | None = None  # (q, phi, grad) at the last measured state
        self._rho = 0.0
        self.last_info = MPCInfo()

    # ---------------------------------------------------------------- input
    def _reference(self, reference) -> np.ndarray:
        r = np.asarray(reference.detach().cpu().numpy() if hasattr(reference, "detach") else reference, dtype=np.float64)
        if r.shape == (self.n,):
            r = np.tile(r, (self.H, 1))
        if r.shape != (self.H, self.n):
            raise ShapeError(f"reference must have shape ({self.H}, {self.n}) or ({self.n},), got {r.shape}")
        if not np.all(np.isfinite(r)):
            raise NonFiniteInputError("reference holds NaN or inf")
        return r

    def _points(self, points) -> np.ndarray | None:
        if points is None:
            return None
        p = np.asarray(points.detach().cpu().numpy() if hasattr(points, "detach") else points, dtype=np.float32)
        if p.ndim != 2 or p.shape[-1] != self.robot.workspace_dim:
            as_points(p, self.robot.workspace_dim)  # raises the typed error
        keep = np.all(np.isfinite(p), axis=1)  # a depth camera's invalid returns: dropped, not an error
        p = p[keep]
        if self.voxel is not None and len(p):
            p = voxel_downsample(p, self.voxel)
        return np.ascontiguousarray(p) if len(p) else None

    # ---------------------------------------------------------------- step
    def step(self, q, reference, points) -> np.ndarray:
        """``q (n,)`` measured, ``reference (H, n)`` (x_1..x_H) or one goal ``(n,)``, ``points (N, dim)``
        the cloud now (any N, rows with NaN dropped) -> ``u (n,)`` rad/s for the next ``dt``."""
        q = joint_vector(q, self.n, "q")
        ref = self._reference(reference)
        pts = self._points(points)
        H, n, dt = self.H, self.n, self.dt
        u_prev = np.zeros((H, n)) if self._u_prev is None else np.concatenate([self._u_prev[1:], self._u_prev[-1:]])
        xbar = q + dt * np.concatenate([np.zeros((1, n)), np.cumsum(u_prev[:-1], axis=0)])  # (H, n): x_0..x_{H-1}
        xbar = np.clip(xbar, self._lower, self._upper)
        t0 = time.perf_counter()
        r = self.field.query(xbar.astype(np.float32), pts, grad=True, max_distance=self.max_distance)
        query_s = time.perf_counter() - t0
        phi, g = np.asarray(r.distance, np.float64), np.asarray(r.gradient, np.float64)
        index0 = int(np.asarray(r.index)[0])
        self._update_rho(q, phi[0], g[0])
        # phi is a distance: |grad phi| = 1 wherever it is differentiable. The network's gradient points the
        # right way more reliably than it is long (norms of 0.1 were met near obstacles, which made the
        # barrier row unmeetable); the rows use its direction
        norm = np.linalg.norm(g, axis=1, keepdims=True)
        g = np.where(norm > 1e-3, g / np.maximum(norm, 1e-12), 0.0)
        # g_k^T u_k + g_k^T x_k >= gamma + rho - phi_k + g_k^T xbar_k  (x_0 = q = xbar_0: the x term is the constant g_0^T q)
        rhs = self.gamma + self._rho * (1 + ANTICIPATION) - phi + np.einsum("kn,kn->k", g, xbar)
        rhs[0] -= g[0] @ q
        far = phi >= self.max_distance  # the truncation: inactive rows
        rhs[far] = -np.inf
        t1 = time.perf_counter()
        res = self._qp.solve(q, ref, g, rhs, u_prev.ravel())
        solve_s = time.perf_counter() - t1
        status = str(res.info.status)
        info = self.last_info
        if res.x is None or status.lower() != "solved" or not np.all(np.isfinite(res.x)):
            u = self._fallback(phi[0], g[0])
            info.fallbacks += 1
            status = f"fallback ({status})"
            self._u_prev = None
        else:
            sol = res.x[: H * n].reshape(H, n)
            u = np.clip(sol[0], -self.u_max, self.u_max)
            self._u_prev = sol
            x = q + dt * np.concatenate([np.zeros((1, n)), np.cumsum(sol[:-1], 0)])  # x_0..x_{H-1}
            lhs = np.concatenate([[g[0] @ sol[0]], np.einsum("kn,kn->k", g[1:], sol[1:] + x[1:])])
            info.active = [int(k) for k in np.flatnonzero(~far & (lhs - rhs < 1e-4))]
        info.status, info.solve_s, info.query_s, info.phi, info.index, info.rho = status, solve_s, query_s, float(phi[0]), index0, self._rho
        info.steps += 1
        return u

    def _update_rho(self, q: np.ndarray, phi: float, g: np.ndarray) -> None:
        if self._last is not None and phi < self.max_distance and self._last[1] < self.max_distance:
            q0, phi0, g0 = self._last
            own = 0.5 * (g + g0) @ (q - q0)  # what the robot's own motion explains
            closing = max(0.0, -((phi - phi0) - own) / self.dt)
            self._rho = (1 - RHO_SMOOTHING) * self._rho + RHO_SMOOTHING * closing
        elif phi >= self.max_distance:
            self._rho = 0.0
        self._last = (q.copy(), float(phi), g.copy())

    def _fallback(self, phi: float, g: np.ndarray) -> np.ndarray:
        need = self.gamma + self._rho * (1 + ANTICIPATION) - phi  # g^T u >= need (g of unit length)
        if need <= 0:
            return np.zeros(self.n)
        n2 = float(g @ g)
        if n2 < 1e-12:
            return np.zeros(self.n)
        u = g * need / n2
        scale = np.max(np.abs(u) / self.u_max)
        return u / scale if scale > 1 else u
