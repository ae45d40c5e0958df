"""What CHOMP and STOMP share: the discretised trajectory, its finite-difference metrics, the initial
guesses, joint limits, and the result they return.

A trajectory is ``T`` free waypoints between the fixed start and goal over unit time (``dt = 1 / (T + 1)``).
CHOMP's metric is the velocity one (``A = K^T K``, ``K`` first differences: tridiagonal 2, -1), STOMP's
the acceleration one (``R = A2^T A2``, ``A2`` second differences, pentadiagonal). CHOMP's smoothness
gradient adds the fixed ends' linear term; STOMP's ``R`` samples noise and weighs the control cost of the
free waypoints alone, as its paper does.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ...errors import InvalidInputError, NonFiniteInputError, ShapeError
from ...robots.motion import motion_limits
from ...robots.robot import Robot
from ..timing import time_states
from ...geometry.distance_grid import DistanceGrid
from .costs import CostWeights, SphereCosts

TIMING_STEP = 0.01  # rad: the output's states for the time allocation, as ours


@dataclass(frozen=True, eq=False)
class BaselineResult:
    """One baseline run. ``success``: the optimiser ended with a trajectory its own representation (the
    sphere model on the grid, densified to the options' ``check_resolution``) calls free -- the exact
    checker is the experiment's judge, not the baseline's. ``waypoints (T + 2, dof)`` the trajectory;
    ``states (M, dof)`` and ``times (M,)`` its time-optimal timing under the robot's velocity and
    acceleration limits (``duration_s`` = ``times[-1]``); ``planning_time_s`` everything from the call to
    the timed output (the grid is the caller's, built once per scene); ``iterations`` (None where the
    solver does not report them); ``cost`` the objective at ``waypoints``; ``reason`` why it failed."""

    success: bool
    waypoints: np.ndarray
    states: np.ndarray
    times: np.ndarray
    planning_time_s: float
    iterations: int | None
    cost: float
    method: str
    reason: str = ""
    info: dict = field(default_factory=dict)

    @property
    def duration_s(self) -> float:
        return float(self.times[-1]) if len(self.times) else float("nan")

    @property
    def length(self) -> float:
        """Joint-space length (rad) of the waypoint polyline."""
        return float(np.linalg.norm(np.diff(self.waypoints, axis=0), axis=1).sum())


def velocity_metric(T: int) -> np.ndarray:
    """``(T, T)`` ``K^T K`` of first differences with both ends fixed: tridiagonal (2, -1)."""
    return 2 * np.eye(T) - np.eye(T, k=1) - np.eye(T, k=-1)


def acceleration_metric(T: int) -> np.ndarray:
    """``(T, T)`` ``A^T A`` of second differences over the ``T + 2`` states with both ends fixed."""
    A = np.zeros((T + 2, T))
    for t in range(T + 2):  # row t: x_{t-1} - 2 x_t + x_{t+1} of the padded trajectory's free part
        for off, w in ((-1, 1.0), (0, -2.0), (1, 1.0)):
            k = t + off - 1
            if 0 <= k < T:
                A[t, k] += w
    return A.T @ A


def initial_trajectory(start: np.ndarray, goal: np.ndarray, T: int, path: np.ndarray | None = None) -> np.ndarray:
    """``(T + 2, dof)``: the straight line from ``start`` to ``goal`` (the papers' initialisation), or the
    polyline ``path (K, dof)`` (which must start at ``start`` and end at ``goal``) resampled uniformly by
    arc length."""
    if path is None:
        s = np.linspace(0.0, 1.0, T + 2)[:, None]
        return (1 - s) * start + s * goal
    p = np.asarray(path, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != len(start) or len(p) < 2:
        raise ShapeError(f"an initial path must be (K >= 2, {len(start)}), got {p.shape}")
    if not (np.allclose(p[0], start, atol=1e-6) and np.allclose(p[-1], goal, atol=1e-6)):
        raise InvalidInputError("an initial path must start at the start and end at the goal")
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    if arc[-1] <= 0:
        return initial_trajectory(start, goal, T)
    u = np.linspace(0.0, arc[-1], T + 2)
    out = np.stack([np.interp(u, arc, p[:, j]) for j in range(p.shape[1])], axis=1)
    out[0], out[-1] = start, goal
    return out


def smooth_limits(xi: np.ndarray, lower: np.ndarray, upper: np.ndarray, inverse: np.ndarray) -> np.ndarray:
    """The free waypoints ``xi (T, dof)`` brought inside the joint limits by the metric's smooth
    projection (Zucker et al. 2013: a violation is removed by a multiple of ``inverse @ v``, which moves
    the neighbouring waypoints along with it), then clipped for what round-off leaves."""
    xi = xi.copy()
    for j in range(xi.shape[1]):
        for _ in range(10):
            v = xi[:, j] - np.clip(xi[:, j], lower[j], upper[j])
            if not v.any():
                break
            k = int(np.argmax(np.abs(v)))
            corr = inverse @ v
            if abs(corr[k]) < 1e-15:
                break
            xi[:, j] -= corr * (v[k] / corr[k])
    return np.clip(xi, lower, upper)


def timed_result(
    robot: Robot,
    method: str,
    Q: np.ndarray,
    success: bool,
    t0: float,
    iterations: int | None,
    cost: float,
    reason: str,
    info: dict,
) -> BaselineResult:
    """The result with ``Q``'s time-optimal timing (inside ``planning_time_s``, as ours)."""
    lim = motion_limits(robot)
    states, times = time_states(Q, lim.velocity, lim.acceleration, TIMING_STEP)
    return BaselineResult(
        success=success,
        waypoints=Q,
        states=states,
        times=times,
        planning_time_s=time.perf_counter() - t0,
        iterations=iterations,
        cost=cost,
        method=method,
        reason=reason,
        info=info,
    )


class BestFree:
    """CHOMP's and STOMP's shared ending: keeps the free trajectory of least cost an optimiser has seen
    (free by its own representation, ``costs.collides`` at the waypoints then densified to
    ``check_resolution``), says when to stop (``polish_iterations`` after the first free one, at the time
    limit, at the last iteration) and makes the result."""

    def __init__(self, costs: SphereCosts, options, t0: float) -> None:
        self.costs, self.options, self.t0 = costs, options, t0
        self.best: np.ndarray | None = None
        self.best_cost = math.inf
        self.free_since: int | None = None

    def stop_after(self, it: int, Q: np.ndarray, cost: float) -> bool:
        """Iteration ``it`` evaluated ``Q (T + 2, dof)`` at ``cost``: whether the optimiser stops here."""
        o = self.options
        if not self.costs.collides(Q[1:-1]).any() and not self.costs.path_collides(Q, o.check_resolution):
            if cost < self.best_cost:
                self.best, self.best_cost = Q.copy(), cost
            self.free_since = it if self.free_since is None else self.free_since
        if self.free_since is not None and it - self.free_since >= o.polish_iterations:
            return True
        return time.perf_counter() - self.t0 > o.time_limit_s or it == o.iterations

    def result(self, robot: Robot, method: str, it: int, Q: np.ndarray, cost: float) -> BaselineResult:
        """The best free trajectory, else the failure at the last evaluated ``Q`` and its ``cost``."""
        info = {"free_at_iteration": self.free_since}
        if self.best is not None:
            return timed_result(robot, method, self.best, True, self.t0, it, self.best_cost, "", info)
        late = time.perf_counter() - self.t0 > self.options.time_limit_s
        reason = "time limit" if late else f"not free after {it} iterations"
        return timed_result(robot, method, Q, False, self.t0, it, cost, reason, info)


def prepare(robot: Robot, start, goal, grid: DistanceGrid, weights: CostWeights):
    """What CHOMP and STOMP start from: the checked ends, the costs (tolerating the ends' own penetration)
    and the robot's motion limits."""
    start, goal = check_ends(robot, start, goal)
    costs = SphereCosts(robot, grid, weights)
    costs.tolerate_ends(start, goal)
    return start, goal, costs, motion_limits(robot)


def check_ends(robot: Robot, start, goal) -> tuple[np.ndarray, np.ndarray]:
    """``start`` and ``goal`` as ``(dof,)`` float64, finite and within the limits, else typed errors."""
    lim = motion_limits(robot)
    out = []
    for name, q in (("start", start), ("goal", goal)):
        a = np.asarray(q, dtype=np.float64)
        if a.shape != (robot.dof,):
            raise ShapeError(f"{name} must be ({robot.dof},) for robot '{robot.name}', got {a.shape}")
        if not np.isfinite(a).all():
            raise NonFiniteInputError(f"{name} holds NaN or inf")
        if ((a < lim.lower - 1e-9) | (a > lim.upper + 1e-9)).any():
            raise InvalidInputError(f"{name} is outside the joint limits")
        out.append(a)
    return out[0], out[1]
