"""planning/shortcut.py: the vertex pass and the partial shortcuts shorten a valid path, keep its ends,
and add only edges the judge allowed."""

import numpy as np

from cssdf.planning.shortcut import partial_shortcut, shortcut
from cssdf.robots.motion import densify

CENTRE, RADIUS = np.array([0.0, 0.0]), 0.5


def free(a, b) -> bool:
    """A disc obstacle in a 2-D C-space, the motion judged at 1 mm."""
    s, _ = densify(np.stack([a, b]), 1e-3)
    return bool((np.linalg.norm(s - CENTRE, axis=1) > RADIUS).all())


def _length(p):
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())


def _zigzag():
    """A valid path around the disc from (-1, 0) to (1, 0) with detours a vertex pass cannot remove."""
    ang = np.linspace(np.pi, 0.0, 9)
    arc = np.stack([0.9 * np.cos(ang), 0.9 * np.sin(ang)], 1)
    arc[1::2] *= 1.3  # out and back: every second vertex sticks out
    return np.concatenate([[[-1.0, 0.0]], arc, [[1.0, 0.0]]])


def test_shortcuts_shorten_keep_the_ends_and_stay_valid():
    path = _zigzag()
    assert all(free(a, b) for a, b in zip(path[:-1], path[1:]))
    v = shortcut(path, free)
    p = partial_shortcut(v, free, 60, np.random.default_rng(0))
    assert np.array_equal(p[0], path[0]) and np.array_equal(p[-1], path[-1])
    assert all(free(a, b) for a, b in zip(p[:-1], p[1:]))
    assert _length(p) < _length(v) <= _length(path)
    optimum = 2 * np.sqrt(1 - RADIUS**2) + RADIUS * (np.pi - 2 * np.arccos(RADIUS))  # tangents and arc
    assert _length(p) < 1.25 * optimum


def test_partial_shortcut_is_seeded_and_counts_its_checks():
    path = shortcut(_zigzag(), free)
    calls = []

    def judge(a, b):
        calls.append(1)
        return free(a, b)

    a = partial_shortcut(path, judge, 10, np.random.default_rng(3))
    assert len(calls) <= 10
    assert np.array_equal(a, partial_shortcut(path, free, 10, np.random.default_rng(3)))
    assert np.array_equal(
        partial_shortcut(path[:2], judge, 10, np.random.default_rng(0)), path[:2]
    )  # one edge: nothing to cut
