"""Certified kinematic bounds: how fast a sphere can move with q, and how far it can reach.

For a revolute joint k upstream of sphere s, ``|dc_s/dq_k|`` is the centre's distance from joint k's
axis, at most its distance from joint k's origin, at most ``rho[s, k]`` = the joint offsets from k to
the sphere's body plus the sphere's local offset. Hence ``|grad h_s| <= |J_s|_F <= lip[s]`` and
``h_s(q) - h_s(q0) >= -lip[s] |q - q0|``: a sphere clear of p by ``h`` cannot touch it within
``h / lip`` rad. For a pair, a joint moving both spheres moves them rigidly together and does not
change their distance (``d|c_i - c_j|/dq_k = n . (a_k x n) |c_i - c_j| = 0``), so only joints moving
exactly one of the two count, each with that sphere's ``rho``. These bounds prune the oracle's search and the query
engine's point culling.

The speed at a configuration grows at most linearly away from it (``growth``). For a revolute joint k the
Jacobian column ``a_k x (c_s - o_k)`` has the length ``d_k``, the centre's distance from joint k's axis.
Joints upstream of k and k itself move that axis and the centre rigidly together (``d_k`` unchanged);
a joint j downstream of k moves the centre relative to the axis at most ``rho[s, j]`` per radian, so
along a unit-speed C-space path ``|d d_k / dt| <= L_k = sqrt(sum_{j downstream of k} rho[s, j]^2)``
(Cauchy-Schwarz); a prismatic column has length 1 always (``L_k = 0``). By Minkowski's inequality
``|J_s(q(t))|_F <= |J_s(q(0))|_F + t * growth[s]`` with ``growth[s] = sqrt(sum_k L_k^2)``: a sphere whose
speed at q is ``A`` moves at most ``A r + growth r^2 / 2`` over ``r`` rad (field/rules/culling.py).

The same holds for the spectral norm ``|J_s|_2`` (the fastest the centre moves per unit of joint speed,
at most ``|J_s|_F``) with its own growth, ``spectral_growth``. Along joint k it changes at ``u^T (dJ/dq_k)
v`` (u, v: its top singular vectors). Column j's derivative along k is ``a_k x col_j`` where k is j or
above it, ``a_j x col_k`` where j is above k: at most ``h[j, k] = rho[s, down(j, k)]`` long (down: the one
of the two nearer the sphere; both are on the chain to its body). Because ``J v = |J|_2 u`` and
``u . (a x u) = 0``, the first kind sums to minus ``sum_{j above k} v_j u . (a_k x col_j)``, so the same
derivative is also ``sum_{j above k} v_j u . (a_j x col_k - a_k x col_j)``, entries at most ``h2[j, k] =
rho[s, j] + rho[s, k]`` (and none for the root joint, which turns J rigidly). Per joint k either column
bounds ``|d|J|_2/dq_k| <= sum_j |v_j| C[j, k]``; with C the shorter of the two per column, ``|J_s|_2``
changes at most ``sigma_max(C)`` per radian along a unit-speed path. Neither growth is always the
smaller (directions count here, lengths there), so the bounds use both (field/rules/culling.py). A
prismatic column (``rho = 1``) follows the same rules.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import RobotModelError
from ..robots.robot import Robot


@dataclass(frozen=True)
class KinematicBounds:
    rho: np.ndarray  # (S, J): per-radian speed bound of sphere s under joint k (0 if k does not move s)
    lip: np.ndarray  # (S,)
    reach: np.ndarray  # (S,): max distance of the centre from the root joint's origin
    root: np.ndarray  # (3,): origin of the root joint (fixed in the base frame)
    pair_lip: np.ndarray  # (P,)
    growth: np.ndarray  # (S,): m/rad^2, how fast sphere s's speed bound |J_s|_F can grow along a unit-speed path
    spectral_growth: np.ndarray  # (S,): m/rad^2, the same for |J_s|_2 (the module doc)

    @property
    def growths(self) -> np.ndarray:
        """``(S, 2)``: ``growth`` and ``spectral_growth``, the order of the speed pairs (field/rules/culling.py)."""
        return np.stack([self.growth, self.spectral_growth], 1)


def kinematic_bounds(robot: Robot) -> KinematicBounds:
    chain = robot.chain
    J = chain.dof
    roots = [i for i, j in enumerate(chain.joints) if j.parent < 0]
    if len(roots) != 1:
        raise RobotModelError(f"robot '{robot.name}' has {len(roots)} root joints: the oracle needs one serial chain")
    lo, hi = robot.lower.double().numpy(), robot.upper.double().numpy()
    offset = np.array([np.linalg.norm(j.T_parent_joint[:3, 3]) for j in chain.joints])
    travel = np.array(
        [max(abs(lo[i]), abs(hi[i])) if j.kind == "prismatic" else 0.0 for i, j in enumerate(chain.joints)]
    )
    # D[k, b]: bound on |origin_b - origin_k| for body b downstream of joint k
    D = np.full((J, J), np.nan)
    for b, jb in enumerate(chain.joints):
        D[b, b] = travel[b]
        p = jb.parent
        if p >= 0:
            known = ~np.isnan(D[:, p])
            D[known, b] = D[known, p] + offset[b] + travel[b]
    anc = chain.ancestors()
    bodies = robot.sphere_body.numpy()
    local = np.linalg.norm(robot.sphere_local, axis=1)
    S = len(bodies)
    rho = np.zeros((S, J))
    for s in range(S):
        b = bodies[s]
        if b < 0:
            continue
        for k in np.flatnonzero(anc[b]):
            rho[s, k] = 1.0 if chain.joints[k].kind == "prismatic" else D[k, b] + local[s]
    lip = np.sqrt((rho**2).sum(1))
    root = roots[0]
    reach = np.where(bodies >= 0, np.nan_to_num(D[root, np.maximum(bodies, 0)]) + local, 0.0)
    pairs = robot.self_collision_pairs.numpy()
    moves = np.zeros((S, J), dtype=bool)
    moves[bodies >= 0] = anc[bodies[bodies >= 0]]
    pair_lip = np.empty(len(pairs))
    for n, (i, j) in enumerate(pairs):
        only = moves[i] ^ moves[j]  # joints moving both leave the distance unchanged
        pair_lip[n] = np.sqrt(((rho[i] + rho[j])[only] ** 2).sum())
    return KinematicBounds(
        rho=rho,
        lip=np.maximum(lip, 1e-9),
        reach=reach,
        root=chain.joints[root].T_parent_joint[:3, 3].copy(),
        pair_lip=np.maximum(pair_lip, 1e-9),
        growth=_growth(chain, rho, moves),
        spectral_growth=_spectral_growth(chain, rho, moves),
    )


def _growth(chain, rho: np.ndarray, moves: np.ndarray) -> np.ndarray:
    """``(S,)``: the module doc's ``growth[s] = sqrt(sum_k L_k^2)`` over the revolute joints k moving s."""
    anc = chain.ancestors()  # anc[j, k]: joint k moves joint j's body
    revolute = np.array([j.kind != "prismatic" for j in chain.joints])
    J = chain.dof
    below = anc & ~np.eye(J, dtype=bool)  # below[j, k]: j is downstream of k
    out = np.zeros(len(rho))
    for s in range(len(rho)):
        L2 = [(rho[s, below[:, k] & moves[s]] ** 2).sum() for k in range(J) if moves[s, k] and revolute[k]]
        out[s] = np.sqrt(sum(L2))
    return out


def _spectral_growth(chain, rho: np.ndarray, moves: np.ndarray) -> np.ndarray:
    """``(S,)``: the module doc's ``sigma_max(C)`` over the joints moving s."""
    anc = chain.ancestors()  # anc[j, k]: joint k moves joint j's body (k is j or above it)
    out = np.zeros(len(rho))
    for s in range(len(rho)):
        js = np.flatnonzero(moves[s])
        if not len(js):
            continue
        r = rho[s, js]
        moved_by = anc[np.ix_(js, js)]  # [a, b]: joint js[b] moves joint js[a]'s body
        h = np.where(moved_by, r[:, None], r[None, :])  # rho of the lower of the two
        h2 = np.where(moved_by.T & ~np.eye(len(js), dtype=bool), r[:, None] + r[None, :], 0.0)  # j above k
        C = np.where(np.linalg.norm(h2, axis=0) < np.linalg.norm(h, axis=0), h2, h)
        out[s] = float(np.linalg.svd(C, compute_uv=False)[0])
    return out
