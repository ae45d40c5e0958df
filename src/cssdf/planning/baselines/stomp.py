"""STOMP (Kalakrishnan et al. 2011) on the sphere model and a ``DistanceGrid``: the paper's second
optimisation baseline, written from the paper.

Each iteration draws ``rollouts`` noisy trajectories ``theta + eps_k``, ``eps_k ~ N(0, R^-1)`` per joint
(``R`` the acceleration metric; the noise scaled so its largest standard deviation over the waypoints is
``noise`` rad, shrinking by ``noise_decay`` an iteration), clipped into the joint limits. Each rollout's
free waypoints get STOMP's state cost ``q`` (``costs.py``: the linear obstacle cost ``max(eps - D, 0)``
times each sphere's speed, our self term); per waypoint the rollouts are weighted
``P = exp(-h (S - min S) / (max S - min S))`` (normalised over the rollouts), and the update is
``theta <- theta + M sum_k P_k eps_k`` with ``M`` = ``R^-1``, each column scaled so its largest entry is
``1 / T``. The trajectory's cost is ``Q = sum q + 1/2 w theta^T R theta``. It stops ``polish_iterations``
after the first trajectory its own representation calls free (densified to ``check_resolution``) and
returns the free one of least ``Q``, or fails at ``iterations`` or ``time_limit_s``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from ..._arrays import check_count, check_number
from ...errors import InvalidInputError
from ...geometry.distance_grid import DistanceGrid
from ...robots.robot import Robot
from .costs import CostWeights
from .trajectory import BaselineResult, BestFree, acceleration_metric, prepare, initial_trajectory


@dataclass(frozen=True)
class STOMPOptions:
    """STOMP's parameters (the experiments run these defaults: docs/planning.md "Optimisation baselines").

    ``waypoints``: free waypoints ``T``; ``rollouts``: noisy trajectories an iteration (``K``);
    ``iterations`` and ``time_limit_s``: the budget; ``noise`` (rad) and ``noise_decay``; ``sensitivity``
    (``h``); ``control_weight`` (``w``, in the reported ``Q`` only, as the paper's update has no control
    term); ``costs``: the hinge margins; ``polish_iterations``; ``check_resolution`` (rad); ``seed``."""

    waypoints: int = 64
    rollouts: int = 16
    iterations: int = 500
    time_limit_s: float = 5.0
    noise: float = 0.2
    noise_decay: float = 1.0
    sensitivity: float = 10.0
    control_weight: float = 1e-6
    costs: CostWeights = CostWeights()
    polish_iterations: int = 10
    check_resolution: float = 0.02
    seed: int = 0

    def __post_init__(self) -> None:
        check_count("waypoints", self.waypoints, 1)
        check_count("rollouts", self.rollouts, 2)
        check_count("iterations", self.iterations, 1)
        check_count("polish_iterations", self.polish_iterations, 0)
        check_count("seed", self.seed, 0)
        check_number("time_limit_s", self.time_limit_s, True, "s")
        check_number("noise", self.noise, True, "rad")
        check_number("sensitivity", self.sensitivity, True, "h")
        check_number("check_resolution", self.check_resolution, True, "rad")
        check_number("control_weight", self.control_weight, False, "w")
        check_number("noise_decay", self.noise_decay, True, "a factor")
        if self.noise_decay > 1:
            raise InvalidInputError(f"noise_decay must be in (0, 1], got {self.noise_decay!r}")
        if not isinstance(self.costs, CostWeights):
            raise InvalidInputError(f"costs must be a CostWeights, got {type(self.costs).__name__}")


def stomp(
    robot: Robot,
    start,
    goal,
    grid: DistanceGrid,
    options: STOMPOptions = STOMPOptions(),
    *,
    initial_path: np.ndarray | None = None,
) -> BaselineResult:
    """STOMP from ``start (dof,)`` to ``goal (dof,)`` among ``grid``'s obstacles; ``initial_path (K, dof)``
    replaces the straight line as the initial guess."""
    t0 = time.perf_counter()
    o = options
    start, goal, costs, lim = prepare(robot, start, goal, grid, o.costs)
    rng = np.random.default_rng(o.seed)
    T, K = o.waypoints, o.rollouts
    R = acceleration_metric(T)
    Rinv = np.linalg.inv(R)
    M = Rinv / (T * Rinv.max(axis=0, keepdims=True))
    L = np.linalg.cholesky(Rinv + 1e-12 * np.eye(T)) / math.sqrt(Rinv.diagonal().max())  # unit peak std
    Q = initial_trajectory(start, goal, T, initial_path)
    Q[1:-1] = np.clip(Q[1:-1], lim.lower, lim.upper)

    def total(Qc: np.ndarray) -> float:
        xi = Qc[1:-1]
        control = 0.5 * o.control_weight * float(np.einsum("tj,ts,sj->", xi, R, xi))
        return float(costs.state_costs(Qc[None]).sum()) + control

    ending = BestFree(costs, o, t0)
    noise = o.noise
    it, cost = 0, math.inf
    for it in range(1, o.iterations + 1):
        cost = total(Q)
        if ending.stop_after(it, Q, cost):
            break  # Q and cost stay the pair last evaluated
        eps = noise * np.einsum("ts,ksj->ktj", L, rng.standard_normal((K, T, robot.dof)))
        rollouts = np.broadcast_to(Q, (K, *Q.shape)).copy()
        rollouts[:, 1:-1] = np.clip(Q[1:-1] + eps, lim.lower, lim.upper)
        eps = rollouts[:, 1:-1] - Q[1:-1]
        S = costs.state_costs(rollouts)  # (K, T)
        lo, hi = S.min(axis=0), S.max(axis=0)
        span = np.where(hi - lo > 1e-12, hi - lo, 1.0)
        P = np.exp(-o.sensitivity * (S - lo) / span)
        P /= P.sum(axis=0, keepdims=True)
        delta = np.einsum("kt,ktj->tj", P, eps)
        Q = Q.copy()
        Q[1:-1] = np.clip(Q[1:-1] + M @ delta, lim.lower, lim.upper)
        noise *= o.noise_decay
    return ending.result(robot, "stomp", it, Q, cost)
