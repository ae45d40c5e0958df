"""A compiled RRTConnect with shortcutting on the sphere model (planning/sphere_checks.py): the sampling
stage of our planners, with no Python per state or per motion.

RRTConnect (Kuffner and LaValle): two trees, from the start and from the goal; each iteration draws a
configuration uniformly in the joint box, extends one tree towards it by at most ``range`` rad, and, when
that extension is free, grows the other tree towards the new node by repeated steps of at most
``range`` until it reaches it (connected) or is blocked; then the trees swap roles. The nearest node is
found by brute force (the trees stay small: a few hundred nodes on the benchmarks). Every node is a valid
state at ``clearance`` (m, the sphere model's gap) and every tree edge a motion that the conservative
advancement shows free with that clearance at every visited state.

Shortcutting, on the same motion check: a greedy pass over the vertices (from each vertex, the farthest
later vertex joined by a free straight motion), then ``shortcuts`` random shortcuts between two points on
the path's edges (as OMPL's ``shortcutPath``), each kept when its motion is free and shorter.

The compiled calls run ``ITERATIONS`` iterations at a time; between them Python reads the clock, so the
time limit is kept to within one batch. The seed fixes numba's generator: one seed, one path.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from numba import njit

from ..errors import InvalidInputError
from .sphere_checks import PROBES, SphereChecks, motion_ok, new_work, state_ok

ITERATIONS = 64  # RRTConnect iterations per compiled call (one clock reading each)


@dataclass(frozen=True)
class RRTOptions:
    """``range`` (rad): the longest extension; ``clearance`` (m): the sphere model's gap every state of
    the search keeps (beyond ``PROTRUSION``); ``max_nodes``: per tree; ``shortcuts``: random shortcuts
    after the vertex pass."""

    range: float = 1.0
    clearance: float = 0.005
    max_nodes: int = 50_000
    shortcuts: int = 60

    def __post_init__(self) -> None:
        for name in ("range", "clearance"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise InvalidInputError(f"RRTOptions.{name} must be a finite number >= 0, got {v!r}")
        if self.range <= 0:
            raise InvalidInputError(f"RRTOptions.range must be > 0 (rad), got {self.range!r}")
        for name, least in (("max_nodes", 2), ("shortcuts", 0)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < least:
                raise InvalidInputError(f"RRTOptions.{name} must be an int >= {least}, got {v!r}")


@dataclass(frozen=True)
class SamplingResult:
    """``path (K, dof)`` or None; ``raw_nodes`` the path's nodes before shortcutting; ``iterations``,
    ``nodes`` (both trees), ``seconds`` (search and shortcut)."""

    path: np.ndarray | None
    raw_nodes: int
    iterations: int
    nodes: int
    seconds: float


@njit(cache=True)
def _seed(seed):  # pragma: no cover
    np.random.seed(seed)


@njit(cache=True)
def _nearest(tree, n, x):  # pragma: no cover
    best, arg = 1e300, 0
    for i in range(n):
        d = 0.0
        for j in range(x.shape[0]):
            d += (tree[i, j] - x[j]) ** 2
        if d < best:
            best, arg = d, i
    return arg


@njit(cache=True)
def _steer(a, b, rng, out):  # pragma: no cover
    """``out`` = b, or the point ``rng`` rad from a towards b; True when it is b."""
    d = 0.0
    for j in range(a.shape[0]):
        d += (b[j] - a[j]) ** 2
    d = math.sqrt(d)
    if d <= rng:
        out[:] = b
        return True
    for j in range(a.shape[0]):
        out[j] = a[j] + (b[j] - a[j]) * (rng / d)
    return False


@njit(cache=True)
def _grow(trees, parents, counts, state, iters, rng, kin, model, grid, prims, margin, max_steps):  # pragma: no cover
    """Run ``iters`` RRTConnect iterations. ``state``: [active tree, iterations so far, node of tree 0,
    node of tree 1] (the last two set when the trees connect). Returns 1 when connected, -1 when a tree
    is full, else 0."""
    dof = trees.shape[2]
    cap = trees.shape[1]
    w = new_work(kin, model)
    x = np.empty(dof)
    y = np.empty(dof)
    lo, hi = model.lower, model.upper
    for _ in range(iters):
        state[1] += 1
        a = state[0]
        b = 1 - a
        state[0] = b
        for j in range(dof):
            x[j] = lo[j] + np.random.random() * (hi[j] - lo[j])
        i = _nearest(trees[a], counts[a], x)
        _steer(trees[a, i], x, rng, y)
        if not state_ok(y, kin, model, grid, prims, margin, w):
            continue
        if not motion_ok(trees[a, i], y, kin, model, grid, prims, margin, max_steps, w, PROBES):
            continue
        if counts[a] >= cap or counts[b] >= cap:
            return -1
        new = counts[a]
        trees[a, new] = y
        parents[a, new] = i
        counts[a] += 1
        # connect: tree b grows towards the new node until it reaches it or is blocked
        k = _nearest(trees[b], counts[b], y)
        while True:
            reached = _steer(trees[b, k], y, rng, x)
            if not motion_ok(trees[b, k], x, kin, model, grid, prims, margin, max_steps, w, PROBES):
                break
            if counts[b] >= cap:
                return -1
            m = counts[b]
            trees[b, m] = x
            parents[b, m] = k
            counts[b] += 1
            k = m
            if reached:
                state[2 + a] = new
                state[2 + b] = k
                return 1
    return 0


@njit(cache=True)
def _polyline_point(path, n, s, out):  # pragma: no cover
    """The point at arc length ``s`` along ``path[:n]``; returns the index of its edge."""
    for e in range(n - 1):
        L = 0.0
        for j in range(path.shape[1]):
            L += (path[e + 1, j] - path[e, j]) ** 2
        L = math.sqrt(L)
        if s <= L or e == n - 2:
            u = 0.0 if L <= 0.0 else min(s / L, 1.0)
            for j in range(path.shape[1]):
                out[j] = path[e, j] + u * (path[e + 1, j] - path[e, j])
            return e
        s -= L
    return 0


@njit(cache=True)
def _shortcut(path, rounds, kin, model, grid, prims, margin, max_steps):  # pragma: no cover
    """The module doc's two passes; returns the shortened path."""
    K, dof = path.shape
    w = new_work(kin, model)
    keep = np.empty((K, dof))
    keep[0] = path[0]
    n = 1
    i = 0
    while i < K - 1:
        j = K - 1
        while j > i + 1 and not motion_ok(path[i], path[j], kin, model, grid, prims, margin, max_steps, w, PROBES):
            j -= 1
        keep[n] = path[j]
        n += 1
        i = j
    p = keep
    a = np.empty(dof)
    b = np.empty(dof)
    for _ in range(rounds):
        if n < 3:
            break
        total = 0.0
        for e in range(n - 1):
            d = 0.0
            for j in range(dof):
                d += (p[e + 1, j] - p[e, j]) ** 2
            total += math.sqrt(d)
        s1, s2 = np.random.random() * total, np.random.random() * total
        if s1 > s2:
            s1, s2 = s2, s1
        e1 = _polyline_point(p, n, s1, a)
        e2 = _polyline_point(p, n, s2, b)
        if e1 == e2:
            continue
        if not motion_ok(a, b, kin, model, grid, prims, margin, max_steps, w, PROBES):
            continue
        # p[:e1+1], a, b, p[e2+1:]
        q = np.empty((n + 2, dof))
        m = 0
        for t in range(e1 + 1):
            q[m] = p[t]
            m += 1
        q[m] = a
        m += 1
        q[m] = b
        m += 1
        for t in range(e2 + 1, n):
            q[m] = p[t]
            m += 1
        p, n = q, m
    return p[:n].copy()


def rrt_connect(
    checks: SphereChecks, start, goal, time_limit: float, seed: int | None = None, options: RRTOptions | None = None
) -> SamplingResult:
    """RRTConnect from ``start`` to ``goal`` ``(dof,)`` on ``checks``, then shortcut (module doc). Both
    ends must be valid states at the clearance (the caller's ``approach`` handles ends that are not);
    ``time_limit`` (s) bounds the search."""
    o = options or RRTOptions()
    t0 = time.perf_counter()
    a = np.ascontiguousarray(start, np.float64)
    b = np.ascontiguousarray(goal, np.float64)
    dof = len(a)
    _seed(np.int64(0 if seed is None else seed))
    cap = int(o.max_nodes)
    trees = np.empty((2, cap, dof))
    parents = np.full((2, cap), -1, np.int64)
    trees[0, 0], trees[1, 0] = a, b
    counts = np.ones(2, np.int64)
    state = np.zeros(4, np.int64)
    args = (checks.kin, checks.model, checks.grid, checks.prims, float(o.clearance), np.int64(_MAX_STEPS))
    if checks.motion(a, b, o.clearance):
        raw = np.stack([a, b])
    else:
        status = 0
        while status == 0 and time.perf_counter() - t0 < time_limit:
            status = _grow(trees, parents, counts, state, ITERATIONS, float(o.range), *args)
        if status != 1:
            return SamplingResult(None, 0, int(state[1]), int(counts.sum()), time.perf_counter() - t0)
        raw = _join(trees, parents, int(state[2]), int(state[3]))
    path = _shortcut(raw, int(o.shortcuts), *args) if len(raw) > 2 else raw
    return SamplingResult(path, len(raw), int(state[1]), int(counts.sum()), time.perf_counter() - t0)


_MAX_STEPS = 100_000  # states one search motion may visit: at the clearance it needs at most L max(lip) / clearance


def _join(trees: np.ndarray, parents: np.ndarray, i0: int, i1: int) -> np.ndarray:
    """The path start -> node i0 of tree 0 = node i1 of tree 1 -> goal."""
    head = []
    i = i0
    while i >= 0:
        head.append(trees[0, i])
        i = parents[0, i]
    tail = []
    i = parents[1, i1]  # node i1 is the same configuration as node i0
    while i >= 0:
        tail.append(trees[1, i])
        i = parents[1, i]
    return np.ascontiguousarray(np.stack(head[::-1] + tail))
