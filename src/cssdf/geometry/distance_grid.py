"""``DistanceGrid``: a signed Euclidean distance field sampled on a regular grid, the workspace representation the
optimisation baselines (CHOMP, STOMP: ``planning/baselines/``) plan on, as their papers do.

``from_scene(scene, bounds, resolution)``: the scene's exact signed distance (``Scene.sdf``, negative
inside) at every node: what CHOMP's and STOMP's papers use, a field precomputed from the known
environment. (A surface cloud's field would be unsigned: a body deep inside an object seen only as its
surface would look free, and the papers' straight-line start runs through obstacles; so the baselines get
the scene.)

``query(x)`` interpolates the nodes' values and their central-difference gradients multilinearly.
Outside the grid's box the value is the clamped point's plus the distance to the box, and the gradient
points away from it; the experiments size the box so that everything within a cost's reach of an
obstacle lies inside (``covering_bounds``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from .._arrays import check_count
from ..errors import InvalidInputError, NonFiniteInputError, ShapeError

MAX_NODES = 20_000_000  # 160 MB of float64 values (and three gradient components): refused beyond


@dataclass(frozen=True, eq=False)
class DistanceGrid:
    """Nodes ``origin + resolution * index``; ``values (n_0, ..., n_{dim-1})`` the signed distance at each (m,
    negative inside obstacles), ``gradient (dim, n_0, ...)`` its central differences."""

    origin: np.ndarray
    resolution: float
    values: np.ndarray
    gradient: np.ndarray
    _kernel_arrays: tuple = field(init=False, repr=False)  # values (n,), gradients (n, dim), shape: C order

    def __post_init__(self) -> None:
        if self.values.ndim not in (2, 3) or self.gradient.shape != (self.values.ndim, *self.values.shape):
            raise ShapeError(
                f"a grid's values must be 2-D or 3-D with gradient (dim, *values.shape), got {self.values.shape} "
                f"and {self.gradient.shape}"
            )
        for a in (self.origin, self.values, self.gradient):
            a.setflags(write=False)  # the kernel's flat copies below stay those of these arrays
        flat = (
            np.ascontiguousarray(self.values.ravel()),
            np.ascontiguousarray(self.gradient.reshape(self.values.ndim, -1).T),
            np.asarray(self.values.shape, dtype=np.int64),
        )
        object.__setattr__(self, "_kernel_arrays", flat)

    @property
    def dim(self) -> int:
        return self.values.ndim

    @property
    def shape(self) -> tuple[int, ...]:
        return self.values.shape

    @classmethod
    def from_scene(cls, scene, bounds: np.ndarray, resolution: float) -> "DistanceGrid":
        """The signed distance of ``scene`` (its dimension) on the nodes covering ``bounds (2, dim)``."""
        origin, shape = _layout(bounds, resolution, scene.dim)
        nodes = _nodes(origin, shape, resolution)
        values = np.empty(len(nodes))
        for k in range(0, len(nodes), 1_000_000):  # bounded temporaries for large grids
            values[k : k + 1_000_000] = scene.sdf(nodes[k : k + 1_000_000])
        values = values.reshape(shape)
        if not np.isfinite(values).all():  # an empty scene: no obstacle anywhere
            values = np.where(np.isfinite(values), values, _far(shape, resolution))
        grad = np.stack(np.gradient(values, resolution), axis=0)  # every axis has >= 2 nodes (_layout)
        return cls(np.asarray(origin, np.float64), float(resolution), values, grad)

    def query(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``x (..., dim)`` -> ``(distance (...), gradient (..., dim))`` by multilinear interpolation."""
        x = np.asarray(x, dtype=np.float64)
        if x.ndim == 0 or x.shape[-1] != self.dim:
            raise ShapeError(f"points must be (..., {self.dim}), got {x.shape}")
        if not np.isfinite(x).all():
            raise NonFiniteInputError("points hold NaN or inf")
        lead = x.shape[:-1]
        flat = np.ascontiguousarray(x.reshape(-1, self.dim))
        d = np.empty(len(flat))
        g = np.empty((len(flat), self.dim))
        values, gradient, shape = self._kernel_arrays
        _query_nb(values, gradient, self.origin, self.resolution, shape, flat, d, g)
        return d.reshape(lead), g.reshape(*lead, self.dim)


@njit(cache=True)
def _query_nb(values, gradient, origin, res, shape, x, d, g):  # pragma: no cover
    """Multilinear value and gradient at each row of ``x (N, dim)``; outside the box, the clamped point's
    value plus the distance to the box, the gradient pointing away from it."""
    dim = x.shape[1]
    strides = np.empty(dim, dtype=np.int64)
    acc = 1
    for a in range(dim - 1, -1, -1):
        strides[a] = acc
        acc *= shape[a]
    i0 = np.empty(dim, dtype=np.int64)
    f = np.empty(dim)
    out = np.empty(dim)
    for n in range(x.shape[0]):
        away = 0.0
        for a in range(dim):
            hi = origin[a] + (shape[a] - 1) * res
            xc = min(max(x[n, a], origin[a]), hi)
            out[a] = x[n, a] - xc
            away += out[a] * out[a]
            u = (xc - origin[a]) / res
            k = min(int(np.floor(u)), shape[a] - 2)
            i0[a] = k
            f[a] = u - k
        dn = 0.0
        for a in range(dim):
            g[n, a] = 0.0
        for corner in range(1 << dim):
            w = 1.0
            idx = 0
            for a in range(dim):
                b = (corner >> a) & 1
                w *= f[a] if b else 1.0 - f[a]
                idx += (i0[a] + b) * strides[a]
            dn += w * values[idx]
            for a in range(dim):
                g[n, a] += w * gradient[idx, a]
        if away > 0.0:
            away = np.sqrt(away)
            dn += away
            for a in range(dim):
                g[n, a] = out[a] / away
        d[n] = dn


def covering_bounds(obstacle_points: np.ndarray, workspace: np.ndarray, pad: float) -> np.ndarray:
    """``(2, dim)``: the box of ``obstacle_points (N, dim)`` grown by ``pad`` (m), within ``workspace
    (2, dim)`` -- every place within ``pad`` of an obstacle that a robot's sphere can reach."""
    p = np.asarray(obstacle_points, dtype=np.float64)
    w = np.asarray(workspace, dtype=np.float64)
    if len(p) == 0:
        return w.copy()
    lo = np.maximum(p.min(axis=0) - pad, w[0])
    hi = np.minimum(p.max(axis=0) + pad, w[1])
    return np.stack([lo, np.maximum(hi, lo)])


def _layout(bounds: np.ndarray, resolution: float, dim: int) -> tuple[np.ndarray, tuple[int, ...]]:
    if isinstance(resolution, bool) or not isinstance(resolution, (int, float)) or not resolution > 0:
        raise InvalidInputError(f"resolution must be a number > 0 (m), got {resolution!r}")
    if not math.isfinite(resolution):
        raise InvalidInputError(f"resolution must be finite, got {resolution!r}")
    b = np.asarray(bounds, dtype=np.float64)
    if b.shape != (2, dim):
        raise ShapeError(f"bounds must be (2, {dim}) (lower and upper corners), got {b.shape}")
    if not np.isfinite(b).all() or (b[1] < b[0]).any():
        raise InvalidInputError(f"bounds must be finite with lower <= upper, got {b.tolist()}")
    shape = tuple(int(n) for n in np.maximum(2, np.ceil((b[1] - b[0]) / resolution).astype(np.int64) + 1))
    n = math.prod(shape)
    check_count("grid nodes", n, 1)
    if n > MAX_NODES:
        raise InvalidInputError(
            f"a grid of {shape} nodes ({n}) at resolution {resolution} m exceeds {MAX_NODES}: coarsen it or shrink "
            "the bounds"
        )
    return b[0].copy(), shape


def _nodes(origin: np.ndarray, shape: tuple[int, ...], resolution: float) -> np.ndarray:
    axes = [origin[a] + resolution * np.arange(n) for a, n in enumerate(shape)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, len(shape))


def _far(shape: tuple[int, ...], resolution: float) -> np.ndarray:
    """No obstacle in the grid: every node as far as the grid's diagonal (beyond any cost's reach)."""
    return np.full(shape, resolution * math.sqrt(sum(n * n for n in shape)))
