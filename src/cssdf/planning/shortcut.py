"""Shortening a valid polyline with the judge's own motion check (ours; the OMPL baselines use OMPL's
simplifier): greedy -- from each kept vertex, the farthest later vertex it connects to directly."""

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
