"""Sampling (q, p) pairs for the paper's data strategies, before labelling.

Samples come in groups that share one point p (``group`` ids): the virtual point (self-collision
samples), points uniform in the extended workspace, and points on or near the robot's own spheres in a
random configuration (biased toward the boundary). Strategies:

- ``uniform``: q uniform in the extended joint box, p as above without the biased part.
- ``balanced``: uniform, then neighbourhood perturbation of the minority class (q + N(0, 0.1 rad)
  within its group) while the class ratio exceeds ``tau`` = 1.25 either way; plus the biased points.
- ``complete``: balanced plus boundary mining: each sample's nearest opposite-class neighbour in its
  group (cKDTree), bisection on the segment to the boundary, the boundary sample added to its class.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from scipy.spatial import cKDTree

from ..errors import InvalidInputError
from ..robots._fast_spheres import point_inside_kernel
from ..robots.robot import Robot

STRATEGIES = ("uniform", "balanced", "complete")


@dataclass(frozen=True)
class SamplingConfig:
    group_size: int = 16  # configurations per point
    virtual_fraction: float = 0.2  # share of groups with the virtual point (self-collision only)
    biased_fraction: float = 0.4  # share of point groups placed on or near the robot (balanced/complete)
    tau: float = 1.25
    perturbation: float = 0.1  # rad
    bisection_steps: int = 20
    knn: str = "ckdtree"  # nearest-neighbour index for boundary mining: "ckdtree" or "hnsw" (faiss)
    box: str = "extended"  # q sampling box: the paper's extended limits, or "limits" (where a robot operates)


BOXES = ("extended", "limits")


def sampling_box(robot: Robot, box: str) -> tuple[np.ndarray, np.ndarray]:
    c = robot.cspace
    return (c.lower, c.upper) if box == "limits" else (c.extended_lower, c.extended_upper)


def colliding(robot: Robot, q: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Sphere-model label of paired samples: self-collision, outside the limits, or p inside a sphere."""
    s, self_hit = robot.spheres_and_self_collision(q)
    hit = np.empty(len(q), dtype=np.bool_)
    point_inside_kernel(np.ascontiguousarray(s, dtype=np.float64), np.ascontiguousarray(p, dtype=np.float64), hit)
    lo, hi = robot.lower.double().numpy(), robot.upper.double().numpy()
    out = ((q < lo) | (q > hi)).any(-1)
    return hit | out | self_hit


def base_samples(robot: Robot, n: int, rng: np.random.Generator, cfg: SamplingConfig, biased: bool):
    """``q (n, dof)``, ``p (n, dim)``, ``group (n,)``: the uniform (and optionally biased) part."""
    lo, hi = sampling_box(robot, cfg.box)
    G = cfg.group_size
    n_groups = max(1, int(np.ceil(n / G)))
    wlo, whi = robot.workspace_bounds.double().numpy()
    kind = rng.random(n_groups)
    points = wlo + rng.random((n_groups, len(wlo))) * (whi - wlo)
    points[kind < cfg.virtual_fraction] = robot.cspace.virtual_point
    q = lo + rng.random((n_groups * G, robot.dof)) * (hi - lo)
    if biased:
        # points on or near a sphere of a random configuration; that group's q around the configuration
        sel = np.flatnonzero((kind >= cfg.virtual_fraction) & (rng.random(n_groups) < cfg.biased_fraction))
        if len(sel):
            q_ref = lo + rng.random((len(sel), robot.dof)) * (hi - lo)
            s = robot.spheres(torch.as_tensor(q_ref)).numpy()
            k = rng.integers(0, robot.num_spheres, len(sel))
            c, r = s[np.arange(len(sel)), k, :-1], s[np.arange(len(sel)), k, -1]
            u = rng.standard_normal(c.shape)
            u /= np.linalg.norm(u, axis=1, keepdims=True)
            points[sel] = c + u * (r * rng.uniform(0.5, 1.5, len(sel)))[:, None]
            rows = (sel[:, None] * G + np.arange(G)).ravel()
            q[rows] = np.repeat(q_ref, G, 0) + rng.normal(0, 0.3, (len(rows), robot.dof))
    group = np.repeat(np.arange(n_groups), G)
    p = points[group]
    return q[:n], p[:n], group[:n]


def balance(robot: Robot, q, p, group, label, rng: np.random.Generator, cfg: SamplingConfig, max_rounds: int = 8):
    """Perturb minority-class samples (within their group) until the class ratio is within tau."""
    for _ in range(max_rounds):
        n_col, n_free = int(label.sum()), int((~label).sum())
        if n_col == 0 or n_free == 0 or max(n_col, n_free) / min(n_col, n_free) <= cfg.tau:
            break
        minority = label if n_col < n_free else ~label
        src = np.flatnonzero(minority)
        need = abs(n_col - n_free)
        pick = rng.choice(src, size=min(need * 2, 4 * len(src)))
        qn = q[pick] + rng.normal(0, cfg.perturbation, (len(pick), robot.dof))
        ln = colliding(robot, qn, p[pick])
        keep = ln == label[pick]  # stays in the minority class: a neighbour of the same kind
        keep &= np.cumsum(keep) <= need
        q, p, group = (
            np.concatenate([q, qn[keep]]),
            np.concatenate([p, p[pick][keep]]),
            np.concatenate([group, group[pick][keep]]),
        )
        label = np.concatenate([label, ln[keep]])
    return q, p, group, label


KNN = ("ckdtree", "hnsw")


def _nearest(ref: np.ndarray, query: np.ndarray, knn: str) -> np.ndarray:
    """Index into ``ref`` of each query's nearest neighbour.

    ``ckdtree`` (default) is exact and, measured here, faster than HNSW in 7-D; ``hnsw`` (faiss, optional
    dependency ``pip install faiss-cpu``) is approximate and meant for high-DoF robots.
    """
    if knn == "ckdtree":
        return cKDTree(ref).query(query)[1]
    if knn == "hnsw":
        try:
            import faiss
        except ImportError as exc:
            raise InvalidInputError("knn 'hnsw' needs faiss: pip install faiss-cpu") from exc
        index = faiss.IndexHNSWFlat(ref.shape[1], 32)
        index.add(np.ascontiguousarray(ref, dtype=np.float32))
        return index.search(np.ascontiguousarray(query, dtype=np.float32), 1)[1][:, 0].astype(np.int64)
    raise InvalidInputError(f"unknown knn '{knn}': valid are {', '.join(KNN)}")


def nearest_opposite(q: np.ndarray, group: np.ndarray, label: np.ndarray, knn: str = "ckdtree") -> np.ndarray:
    """Index of each sample's nearest opposite-class sample in its group (-1 if none)."""
    out = -np.ones(len(q), dtype=np.int64)
    order = np.argsort(group, kind="stable")
    bounds = np.flatnonzero(np.diff(group[order])) + 1
    for idx in np.split(order, bounds):
        lab = label[idx]
        if lab.all() or not lab.any():
            continue
        for cls in (True, False):
            mine, other = idx[lab == cls], idx[lab != cls]
            out[mine] = other[_nearest(q[other], q[mine], knn)]
    return out


def bisect(
    robot: Robot, q_in: np.ndarray, q_out: np.ndarray, p: np.ndarray, steps: int
) -> tuple[np.ndarray, np.ndarray]:
    """Boundary points on segments from colliding ``q_in`` to free ``q_out``: the last colliding and
    first free configurations after ``steps`` halvings (both within |seg| / 2^steps of the boundary)."""
    a, b = q_in.copy(), q_out.copy()
    for _ in range(steps):
        m = 0.5 * (a + b)
        hit = colliding(robot, m, p)
        a = np.where(hit[:, None], m, a)
        b = np.where(hit[:, None], b, m)
    return a, b


def mine_boundary(robot: Robot, q, p, group, label, cfg: SamplingConfig):
    """Boundary mining: one boundary sample per sample with an opposite neighbour, added to its class."""
    nn = nearest_opposite(q, group, label, cfg.knn)
    has = np.flatnonzero(nn >= 0)
    q_in = np.where(label[has, None], q[has], q[nn[has]])
    q_out = np.where(label[has, None], q[nn[has]], q[has])
    a, b = bisect(robot, q_in, q_out, p[has], cfg.bisection_steps)
    qb = np.where(label[has, None], a, b)  # the boundary sample on this sample's side
    return (
        np.concatenate([q, qb]),
        np.concatenate([p, p[has]]),
        np.concatenate([group, group[has]]),
        np.concatenate([label, label[has]]),
        nn,
    )
