"""CHOMP (Ratliff et al. 2009; Zucker et al. 2013) on the sphere model and a ``DistanceGrid``: the
paper's first optimisation baseline, written from the papers.

The objective is ``U(xi) = F_obs(xi) + lambda F_smooth(xi)`` over the free waypoints ``xi (T, dof)``:
``F_smooth = 1/2 sum |x_{t+1} - x_t|^2 / dt`` (the velocity metric ``A``), ``F_obs`` the arc-length
integral of the obstacle hinge over every moving sphere plus our self term (``costs.py``). Each iteration
takes the covariant step ``xi <- xi - (1 / eta) A^-1 grad U`` (``A`` over ``dt``: ``A^-1 grad F_smooth`` is
exactly the way back to the straight line), its largest joint change capped at ``max_step``, then the
smooth projection into the joint limits. It stops ``polish_iterations`` after the first trajectory its
own representation calls free (densified to ``check_resolution``), and returns the free one of least
objective, or fails at ``iterations`` or ``time_limit_s``.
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
from .trajectory import BaselineResult, BestFree, prepare, initial_trajectory, smooth_limits, velocity_metric


@dataclass(frozen=True)
class CHOMPOptions:
    """CHOMP's parameters (the experiments run these defaults: docs/planning.md "Optimisation baselines").

    ``waypoints``: free waypoints ``T``; ``iterations`` and ``time_limit_s``: the budget; ``learning_rate``
    (``1 / eta``) and ``max_step`` (rad, the largest joint change of one step); ``smoothness_weight``
    (``lambda``); ``costs``: the hinge margins; ``polish_iterations``: steps after the first free
    trajectory; ``check_resolution`` (rad): the densified check of its own success."""

    waypoints: int = 64
    iterations: int = 500
    time_limit_s: float = 5.0
    learning_rate: float = 5.0
    max_step: float = 0.1
    smoothness_weight: float = 0.01
    costs: CostWeights = CostWeights(epsilon=0.1)
    polish_iterations: int = 10
    check_resolution: float = 0.02

    def __post_init__(self) -> None:
        check_count("waypoints", self.waypoints, 1)
        check_count("iterations", self.iterations, 1)
        check_count("polish_iterations", self.polish_iterations, 0)
        check_number("time_limit_s", self.time_limit_s, True, "s")
        check_number("learning_rate", self.learning_rate, True, "1 / eta")
        check_number("max_step", self.max_step, True, "rad")
        check_number("check_resolution", self.check_resolution, True, "rad")
        check_number("smoothness_weight", self.smoothness_weight, False, "lambda")
        if not isinstance(self.costs, CostWeights):
            raise InvalidInputError(f"costs must be a CostWeights, got {type(self.costs).__name__}")


def chomp(
    robot: Robot,
    start,
    goal,
    grid: DistanceGrid,
    options: CHOMPOptions = CHOMPOptions(),
    *,
    initial_path: np.ndarray | None = None,
) -> BaselineResult:
    """CHOMP from ``start (dof,)`` to ``goal (dof,)`` among ``grid``'s obstacles; ``initial_path (K, dof)``
    replaces the straight line as the initial guess."""
    t0 = time.perf_counter()
    o = options
    start, goal, costs, lim = prepare(robot, start, goal, grid, o.costs)
    T = o.waypoints
    dt = 1.0 / (T + 1)
    A = velocity_metric(T)
    Ainv = np.linalg.inv(A)
    b = np.zeros((T, robot.dof))
    b[0], b[-1] = -start, -goal
    Q = initial_trajectory(start, goal, T, initial_path)
    Q[1:-1] = smooth_limits(Q[1:-1], lim.lower, lim.upper, Ainv)
    ending = BestFree(costs, o, t0)
    it, U = 0, math.inf
    for it in range(1, o.iterations + 1):
        xi = Q[1:-1]
        f_obs, g_obs = costs.functional_gradient(Q)
        g_smooth = (A @ xi + b) / dt
        f_smooth = 0.5 * float((np.diff(Q, axis=0) ** 2).sum()) / dt
        U = f_obs + o.smoothness_weight * f_smooth
        if ending.stop_after(it, Q, U):
            break  # Q and U stay the pair last evaluated
        step = o.learning_rate * dt * (Ainv @ (g_obs + o.smoothness_weight * g_smooth))
        peak = float(np.abs(step).max())
        if peak > o.max_step:
            step *= o.max_step / peak
        Q = Q.copy()
        Q[1:-1] = smooth_limits(xi - step, lim.lower, lim.upper, Ainv)
    return ending.result(robot, "chomp", it, Q, U)
