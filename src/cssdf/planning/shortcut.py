"""Shortening a valid polyline with the judge's own motion check (ours; the OMPL baselines use OMPL's
simplifier):

- ``shortcut``: greedy over the vertices -- from each kept vertex, the farthest later vertex it
  connects to directly;
- ``partial_shortcut``: then random shortcuts between points *on* the edges (OMPL's shortcutPath does the
  same): two arc-length positions drawn at random, joined straight when the judge allows, which cuts the
  corners a vertex-only pass must keep. Each attempt is one motion check, so the attempts are few.
"""

from __future__ import annotations

import numpy as np


def shortcut(path: np.ndarray, motion_ok) -> np.ndarray:
    """``path (K, dof)`` -> a sub-sequence of its vertices, start and goal kept, whose every edge
    passed ``motion_ok(a, b)``; consecutive original edges are assumed valid (they were planned)."""
    keep, i, K = [0], 0, len(path)
    while i < K - 1:
        j = K - 1
        while j > i + 1 and not motion_ok(path[i], path[j]):
            j -= 1
        keep.append(j)
        i = j
    return path[keep]


def partial_shortcut(
    path: np.ndarray, motion_ok, attempts: int, rng: np.random.Generator, min_gain: float = 1e-3
) -> np.ndarray:
    """``path (K, dof)``, valid edge by edge -> a path no longer than it, start and goal kept, whose new
    edges each passed ``motion_ok``. ``attempts`` random pairs of positions on different edges; a pair
    is tried only if the straight join saves at least ``min_gain`` rad."""
    path = np.asarray(path, np.float64)
    for _ in range(int(attempts)):
        if len(path) < 3:
            break
        seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        s1, s2 = np.sort(rng.uniform(0.0, cum[-1], 2))
        i1 = min(int(np.searchsorted(cum, s1, side="right")) - 1, len(seg) - 1)
        i2 = min(int(np.searchsorted(cum, s2, side="right")) - 1, len(seg) - 1)
        if i1 == i2:
            continue
        p1 = path[i1] + (s1 - cum[i1]) / max(seg[i1], 1e-12) * (path[i1 + 1] - path[i1])
        p2 = path[i2] + (s2 - cum[i2]) / max(seg[i2], 1e-12) * (path[i2 + 1] - path[i2])
        if (s2 - s1) - np.linalg.norm(p2 - p1) < min_gain:
            continue
        if motion_ok(p1, p2):
            path = np.concatenate([path[: i1 + 1], p1[None], p2[None], path[i2 + 1 :]])
            # a join landing on a vertex (s at an edge's end) leaves a zero-length edge: drop repeats
            keep = np.concatenate([[True], np.linalg.norm(np.diff(path, axis=0), axis=1) > 1e-9])
            path = path[keep]
    return path
