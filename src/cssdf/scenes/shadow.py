"""The space a depth camera's returns hide, filled with points: ``fill_shadow``.

Why: a depth camera sees the near side of what moves in the cell. Behind every return the space is
unknown, and a controller that treats it as free meets faces it was never shown (docs/control.md,
"Occlusion"). Treating the unknown as occupied near what was seen -- within a distance the user can bound,
how far any hidden part of what may enter the cell lies from its seen part (for a box with a side face
in view, its smaller side) -- turns that into a case the controller handles like any other cloud.

What is filled: the centres of a grid of cubes of side ``step`` that are **hidden** (a return lies nearer
the camera within ``step`` of the centre's ray, at the return's range: each return stands for a disc of
that radius across its ray, so the returns of a surface sampled finer than ``step``, some missing, hide
what is behind it) and **within ``depth``** (Euclidean) of a return. Seen space is never filled: a
centre with no return in front of it is free (the camera saw through it), whatever its distance.

Why Euclidean and not along the ray: a fill along each return's ray to ``depth`` covers a slab of
thickness ``depth`` only where the rays meet it head on; a camera above and behind the robot looks down
on a box near it at ~80 degrees to its near face, and 10 cm along those rays is ~2 cm into a 10 cm box,
leaving its far half empty (docs/control.md, "Occlusion").

Guarantee: every point that is hidden and lies within ``depth - step sqrt(3) / 2`` of a return, and whose
cube's centre is hidden too, is within ``step sqrt(3) / 2`` of a filled point (its cube's centre).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from .._arrays import check_number
from ..errors import InvalidInputError, NonFiniteInputError, ShapeError

# returns nearest in direction asked first whether they hide a centre; more where all of them lie
# within the disc and none hides it
NEIGHBOURS = 8
_MAX_CELLS = 4_000_000  # the dense grid over the returns' box grown by depth (a 3 m cube at 2 cm)


def fill_shadow(points: np.ndarray, camera: np.ndarray, depth: float, step: float) -> np.ndarray:
    """``points (N, 3)`` a camera's returns (finite, none at the camera), ``camera (3,)`` its position in
    the same frame, ``depth`` (m, >= 0) how far from a return hidden space counts as occupied, ``step`` (m,
    > 0) the side of the grid filled and the radius a return hides -> ``(N + M, 3)``, the returns first,
    then the ``M`` centres of the hidden cubes within ``depth`` of a return (module doc), in the returns'
    float dtype."""
    check_number("shadow depth", depth, False, "m")
    check_number("shadow step", step, True, "m")
    p = np.asarray(points)
    c = np.asarray(camera, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ShapeError(f"points must be (N, 3), got {p.shape}")
    if c.shape != (3,):
        raise ShapeError(f"camera must be a (3,) position, got {c.shape}")
    if not np.isfinite(c).all():
        raise NonFiniteInputError(f"camera must be finite, got {c}")
    if not np.issubdtype(p.dtype, np.floating):
        p = p.astype(np.float64)
    if not np.isfinite(p).all():
        raise NonFiniteInputError("points must be finite (drop a camera's invalid returns first)")
    if len(p) == 0 or depth == 0:
        return p
    p64 = p.astype(np.float64)
    ray = p64 - c
    rng = np.linalg.norm(ray, axis=1)
    if np.any(rng == 0):
        raise InvalidInputError("a return lies at the camera's position: it has no ray")
    x = _near(p64, depth, step)
    return np.concatenate([p, x[_hidden(x, ray / rng[:, None], rng, c, step)].astype(p.dtype)])


def _near(p: np.ndarray, depth: float, step: float) -> np.ndarray:
    """The centres ``(M, 3)`` of the grid's cubes (side ``step``, aligned to the origin) within ``depth`` of
    a point of ``p (N, 3)``."""
    lo = np.floor((p.min(0) - depth) / step).astype(np.int64)
    hi = np.floor((p.max(0) + depth) / step).astype(np.int64)
    shape = hi - lo + 1
    if np.prod(shape.astype(np.float64)) > _MAX_CELLS:
        raise InvalidInputError(
            f"fill_shadow's grid would hold {int(np.prod(shape.astype(np.float64)))} cubes of {step} m "
            f"(at most {_MAX_CELLS}): fill the moving part of the cloud, or use a coarser step"
        )
    axes = [step * (np.arange(lo[a], hi[a] + 1) + 0.5) for a in range(3)]
    centres = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    d, _ = cKDTree(p).query(centres, distance_upper_bound=depth)
    return centres[d <= depth]


def _hidden(x: np.ndarray, direction: np.ndarray, rng: np.ndarray, camera: np.ndarray, step: float) -> np.ndarray:
    """Per centre of ``x (M, 3)``: a return (unit ``direction (N, 3)`` from the camera, at range ``rng (N,)``)
    nearer the camera and within ``step`` of the centre's ray at the return's range -> ``(M,)`` bool."""
    if len(x) == 0:
        return np.zeros(0, bool)
    v = x - camera
    r = np.linalg.norm(v, axis=1)
    ok = r > 0
    u = np.where(ok[:, None], v / np.where(ok, r, 1.0)[:, None], 0.0)
    tree, bound = cKDTree(direction), step / rng.min()  # a chord is at most its angle, the angle at most step / R
    hidden = np.zeros(len(x), bool)
    ask, k = np.flatnonzero(ok), NEIGHBOURS
    while ask.size:
        k = min(k, len(direction))
        chord, j = tree.query(u[ask], k=k, distance_upper_bound=bound)
        chord, j = chord.reshape(len(ask), k), j.reshape(len(ask), k)
        found = j < len(direction)
        jj = np.where(found, j, 0)
        # a chord c between unit vectors is the angle 2 asin(c / 2); the disc of radius step at range R
        # spans atan(step / R)
        within = found & (2 * np.arcsin(np.minimum(chord, 2.0) / 2) <= np.arctan(step / rng[jj]))
        hidden[ask] = np.any(within & (rng[jj] < r[ask, None]), axis=1)
        # undecided: every neighbour asked lay within the bound, so a nearer return may lie beyond them
        if k == len(direction):
            break
        ask, k = ask[~hidden[ask] & found[:, -1]], 4 * k
    return hidden
