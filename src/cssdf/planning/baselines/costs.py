"""The workspace costs CHOMP and STOMP optimise: the robot's sphere model against a ``DistanceGrid``.

A sphere's clearance is ``D = d(c) - r`` (``d`` the grid's distance at its centre ``c``, ``r`` its radius);
a checked self pair's is ``|c_i - c_j| - r_i - r_j``. CHOMP (Ratliff et al. 2009, Zucker et al. 2013)
penalises a clearance below a margin ``eps`` with a smooth hinge::

    c(D) = -D + eps / 2             D < 0
           (D - eps)^2 / (2 eps)    0 <= D <= eps
           0                        D > eps

STOMP (Kalakrishnan et al. 2011, its ``q_o``) with the linear ``max(eps - D, 0)``: ``state_costs``. Both
weight each sphere's cost by its workspace speed ``|x'|`` along the trajectory (CHOMP's arc-length
integral), so a sphere that does not move costs nothing. Only the spheres some joint moves count against
obstacles (the base's spheres sit on its mount by construction, as the exact checker's mount rule says).
Self-collision is a term of ours, the same cost on the pairs the robot's model checks (the papers'
objectives have none; without it our exact judge would count their self-collisions).

Trajectories here are ``(T + 2, dof)``: the fixed start, ``T`` free waypoints, the fixed goal, over unit
time (``dt = 1 / (T + 1)``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from ..._arrays import check_number
from ...errors import ShapeError
from ...geometry.distance_grid import DistanceGrid
from ...robots.motion import densify
from ...robots.robot import Robot


def hinge(D: np.ndarray, eps: float) -> tuple[np.ndarray, np.ndarray]:
    """``c(D)`` above and its derivative ``dc/dD``, elementwise."""
    inside = D < 0
    near = (D >= 0) & (D < eps)
    c = np.where(inside, -D + 0.5 * eps, np.where(near, (D - eps) ** 2 / (2 * eps), 0.0))
    dc = np.where(inside, -1.0, np.where(near, (D - eps) / eps, 0.0))
    return c, dc


@dataclass(frozen=True)
class CostWeights:
    """``epsilon`` (m): the obstacle margin; ``self_epsilon`` (m): the self pairs' margin; ``self_weight``:
    the self term's weight beside the obstacle term."""

    epsilon: float = 0.05
    self_epsilon: float = 0.02
    self_weight: float = 1.0

    def __post_init__(self) -> None:
        for name in ("epsilon", "self_epsilon"):
            check_number(name, getattr(self, name), True, "m")
        check_number("self_weight", self.self_weight, False, "a weight")


class SphereCosts:
    """``robot``'s spheres against ``grid``: clearances, the costs and CHOMP's functional gradient."""

    def __init__(self, robot: Robot, grid: DistanceGrid, weights: CostWeights) -> None:
        if grid.dim != robot.workspace_dim:
            raise ShapeError(f"a {grid.dim}-D grid for robot '{robot.name}' with a {robot.workspace_dim}-D workspace")
        self.robot = robot
        self.grid = grid
        self.weights = weights
        self.radius = robot.sphere_radius.double().numpy()
        self.moving = robot.moves_mask().numpy().any(axis=1)
        self.pairs = robot.self_collision_pairs.numpy().reshape(-1, 2)
        self.dim = robot.workspace_dim
        self.obstacle_tolerance = np.zeros(int(self.moving.sum()))
        self.self_tolerance = 0.0

    def tolerate_ends(self, start: np.ndarray, goal: np.ndarray) -> None:
        """Let ``collides`` accept, per sphere, as deep a penetration as the given start or goal has (and
        for the self pairs as deep an overlap): the ends are the user's, and a conservative sphere model
        often calls an end a few mm from a shelf colliding where the meshes are free. Deeper is a collision."""
        C = self.centres(np.stack([start, goal]))
        D, _ = self.clearances(C)
        self.obstacle_tolerance = np.maximum(0.0, -D.min(axis=0))
        self.self_tolerance = float(max(0.0, -self.self_terms(C)[0].min()))

    def centres(self, Q: np.ndarray) -> np.ndarray:
        """``Q (..., dof)`` -> sphere centres ``(..., S, dim)``."""
        lead = Q.shape[:-1]
        s = np.asarray(self.robot.spheres(np.ascontiguousarray(Q.reshape(-1, Q.shape[-1]), dtype=np.float64)))
        return s[..., : self.dim].reshape(*lead, -1, self.dim).astype(np.float64)

    def clearances(self, C: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Centres ``C (..., S, dim)`` -> the moving spheres' obstacle clearances ``(..., S_moving)`` and
        their grid gradients ``(..., S_moving, dim)``."""
        d, g = self.grid.query(C[..., self.moving, :])
        return d - self.radius[self.moving], g

    def self_terms(self, C: np.ndarray, linear: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Centres ``C (M, S, dim)`` -> the least self-pair clearance ``(M,)``, the self hinge summed over
        the pairs ``(M,)`` and its gradient in the centres ``(M, S, dim)`` (``linear``: STOMP's
        ``max(eps - D, 0)``, its gradient left zero)."""
        C = np.ascontiguousarray(C, dtype=np.float64)
        least, cost = np.empty(len(C)), np.empty(len(C))
        grad = np.zeros_like(C)
        _self_terms_nb(C, self.pairs, self.radius, self.weights.self_epsilon, bool(linear), least, cost, grad)
        return least, cost, grad

    def collides(self, Q: np.ndarray) -> np.ndarray:
        """``Q (M, dof)`` -> ``(M,)`` bool: some moving sphere inside an obstacle or some self pair overlaps,
        by the grid, beyond what ``tolerate_ends`` allows (the baselines' own judgement of their output)."""
        C = self.centres(Q)
        D, _ = self.clearances(C)
        return (D < -self.obstacle_tolerance).any(axis=-1) | (self.self_terms(C)[0] < -self.self_tolerance)

    def path_collides(self, waypoints: np.ndarray, resolution: float) -> bool:
        """The polyline through ``waypoints (K, dof)`` densified to ``resolution`` rad: any state colliding."""
        states, _ = densify(np.asarray(waypoints, np.float64), resolution)
        return bool(self.collides(states).any())

    def state_costs(self, Q: np.ndarray) -> np.ndarray:
        """``Q (K, T + 2, dof)`` trajectories -> ``(K, T)`` STOMP's per-waypoint cost of the free waypoints:
        its linear obstacle cost ``max(eps - D, 0)`` times each sphere's speed, plus the weighted self term
        in the same form."""
        w = self.weights
        C = self.centres(Q)  # (K, T + 2, S, dim)
        speed = np.linalg.norm(C[:, 2:] - C[:, :-2], axis=-1) * (0.5 * (Q.shape[1] - 1))  # (K, T, S)
        inner = C[:, 1:-1]
        D, _ = self.clearances(inner)
        c = np.maximum(w.epsilon - D, 0.0)
        _, cs, _ = self.self_terms(inner.reshape(-1, *inner.shape[2:]), linear=True)
        return (c * speed[..., self.moving]).sum(-1) + w.self_weight * cs.reshape(c.shape[:2])

    def functional_gradient(self, Q: np.ndarray) -> tuple[float, np.ndarray]:
        """``Q (T + 2, dof)`` -> CHOMP's obstacle objective and its functional gradient at the free waypoints
        ``(T, dof)`` (Zucker et al. 2013: ``J^T |x'| [(I - x^ x^T) grad c - c kappa]`` per sphere,
        ``kappa = |x'|^-2 (I - x^ x^T) x''``), plus the self term's gradient."""
        w = self.weights
        T = Q.shape[0] - 2
        dt = 1.0 / (T + 1)
        C = self.centres(Q)  # (T + 2, S, dim)
        xd = (C[2:] - C[:-2]) / (2 * dt)  # (T, S, dim)
        xdd = (C[2:] - 2 * C[1:-1] + C[:-2]) / dt**2
        Jac = np.asarray(self.robot.sphere_jacobian(np.ascontiguousarray(Q[1:-1])), dtype=np.float64)  # (T,S,dim,dof)
        D, gd = self.clearances(C[1:-1])
        c, dc = hinge(D, w.epsilon)
        m = self.moving
        v = np.linalg.norm(xd[:, m], axis=-1)  # (T, Sm)
        u = xd[:, m] / np.maximum(v, 1e-12)[..., None]
        grad_c = dc[..., None] * gd
        proj = lambda a: a - (a * u).sum(-1, keepdims=True) * u  # noqa: E731  (I - x^ x^T) a
        kappa = proj(xdd[:, m]) / np.maximum(v, 1e-12)[..., None] ** 2
        kappa = np.where((v > 1e-9)[..., None], kappa, 0.0)
        g_ws = v[..., None] * (proj(grad_c) - c[..., None] * kappa)  # (T, Sm, dim)
        grad = np.einsum("tsd,tsdj->tj", g_ws, Jac[:, m])
        value = float((c * v).sum() * dt)
        if len(self.pairs):
            _, cs, g_self = self.self_terms(C[1:-1])
            grad += w.self_weight * np.einsum("tsd,tsdj->tj", g_self, Jac)
            value += w.self_weight * float(cs.sum() * dt)
        return value, grad * dt


@njit(cache=True)
def _self_terms_nb(C, pairs, radius, eps, linear, least, cost, grad):  # pragma: no cover
    """Per state ``m``: the least clearance of the checked pairs, their hinge sum, and the hinge's gradient
    in the centres (accumulated into ``grad (M, S, dim)``, zero on entry); ``linear``: the sum of
    ``eps - D`` instead, no gradient."""
    dim = C.shape[2]
    for m in range(C.shape[0]):
        lo = np.inf
        total = 0.0
        for p in range(pairs.shape[0]):
            i, j = pairs[p, 0], pairs[p, 1]
            r2 = 0.0
            for a in range(dim):
                e = C[m, i, a] - C[m, j, a]
                r2 += e * e
            r = np.sqrt(r2)
            D = r - radius[i] - radius[j]
            lo = min(lo, D)
            if D >= eps:
                continue
            if linear:
                total += eps - D
                continue
            if D < 0:
                total += -D + 0.5 * eps
                dc = -1.0
            else:
                total += (D - eps) ** 2 / (2 * eps)
                dc = (D - eps) / eps
            if r > 1e-12:
                for a in range(dim):
                    n = dc * (C[m, i, a] - C[m, j, a]) / r
                    grad[m, i, a] += n
                    grad[m, j, a] -= n
        least[m] = lo
        cost[m] = total
