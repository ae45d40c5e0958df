"""Spatial hashing of configurations by the voxels their spheres touch (paper Algorithm 1).

The extended workspace is cut into voxels of edge ``resolution``; for a fixed set of configurations
(uniform over the extended joint box), every (configuration, sphere) is filed under each voxel the
sphere intersects. For any point p the voxel's list holds, per sphere, the configurations in which that
sphere may contain p: the candidates of ``Q_c^p``. The oracle uses the nearest of them (in C-space)
whose sphere really contains p as a start for its projections, so that it also finds collision sets in
another basin than q's own.

Storage is CSR over the key ``voxel * S + sphere``: ``offsets`` (V S + 1) and per entry the configuration
index (int32). Built once per robot, in two compiled passes (count, fill), parallel over configurations.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import torch
from numba import njit

from ..robots.robot import Robot


@njit(cache=True)
def _visit(c, r, origin, dx, dims, S, s, counts, fill, fill_cfg, m):  # pragma: no cover
    lo = np.empty(3, dtype=np.int64)
    hi = np.empty(3, dtype=np.int64)
    for a in range(3):
        lo[a] = max(0, int(np.floor((c[a] - r - origin[a]) / dx)))
        hi[a] = min(dims[a] - 1, int(np.floor((c[a] + r - origin[a]) / dx)))
    for i in range(lo[0], hi[0] + 1):
        for j in range(lo[1], hi[1] + 1):
            for k in range(lo[2], hi[2] + 1):
                d2 = 0.0
                for a, v in ((0, i), (1, j), (2, k)):
                    b0 = origin[a] + v * dx
                    e = max(b0 - c[a], 0.0, c[a] - (b0 + dx))
                    d2 += e * e
                if d2 <= r * r:  # the sphere intersects the voxel
                    key = ((i * dims[1] + j) * dims[2] + k) * S + s
                    if fill:  # counts holds the next free slot of each key
                        fill_cfg[counts[key]] = m
                    counts[key] += 1


@njit(cache=True)
def _count_serial(C, radius, origin, dx, dims, counts):  # pragma: no cover
    S = C.shape[1]
    for m in range(C.shape[0]):
        for s in range(S):
            _visit(C[m, s], radius[s], origin, dx, dims, S, s, counts, False, np.zeros(1, np.int32), m)


@njit(cache=True)
def _fill_serial(C, radius, origin, dx, dims, pos, cfg):  # pragma: no cover
    S = C.shape[1]
    for m in range(C.shape[0]):
        for s in range(S):
            _visit(C[m, s], radius[s], origin, dx, dims, S, s, pos, True, cfg, m)


@dataclass
class SpatialHash:
    robot_name: str
    configurations: np.ndarray  # (M, dof) float64
    centres: np.ndarray  # (M, S, 3) float64
    origin: np.ndarray
    resolution: float
    dims: np.ndarray
    offsets: np.ndarray  # (V S + 1,) int64
    entries: np.ndarray  # (E,) int32 configuration indices
    build_seconds: float

    @classmethod
    def build(cls, robot: Robot, n_configs: int = 50000, resolution: float = 0.1, seed: int = 0) -> "SpatialHash":
        t0 = time.perf_counter()
        lo, hi = robot.cspace.extended_lower, robot.cspace.extended_upper
        rng = np.random.default_rng(seed)
        Q = lo + rng.random((n_configs, robot.dof)) * (hi - lo)
        C = robot.spheres(torch.as_tensor(Q)).numpy()[..., :3].copy()
        if robot.workspace_dim == 2:
            C = np.concatenate([C[..., :2], np.zeros(C.shape[:-1] + (1,))], -1)
        b = robot.workspace_bounds.double().numpy()
        origin = np.zeros(3)
        upper = np.full(3, resolution)
        origin[: b.shape[1]], upper[: b.shape[1]] = b[0], b[1]
        if robot.workspace_dim == 2:
            origin[2] = -0.5 * resolution
            upper[2] = 0.5 * resolution
        dims = np.maximum(1, np.ceil((upper - origin) / resolution)).astype(np.int64)
        radius = robot.sphere_radius.double().numpy()
        S = robot.num_spheres
        counts = np.zeros(int(np.prod(dims)) * S, dtype=np.int64)
        # counting and filling write shared arrays: done serially (a compiled pass is already seconds)
        _count_serial(C, radius, origin, resolution, dims, counts)
        offsets = np.zeros(len(counts) + 1, dtype=np.int64)
        np.cumsum(counts, out=offsets[1:])
        entries = np.empty(offsets[-1], dtype=np.int32)
        pos = offsets[:-1].copy()
        _fill_serial(C, radius, origin, resolution, dims, pos, entries)
        return cls(robot.name, Q, C, origin, resolution, dims, offsets, entries, time.perf_counter() - t0)

    @property
    def memory_bytes(self) -> int:
        return int(self.configurations.nbytes + self.centres.nbytes + self.offsets.nbytes + self.entries.nbytes)

    def candidates(self, p: np.ndarray, sphere: int) -> np.ndarray:
        """Configuration indices filed under p's voxel for ``sphere`` (a superset of those containing p)."""
        v = np.floor((np.pad(p, (0, 3 - len(p))) - self.origin) / self.resolution).astype(np.int64)
        if np.any(v < 0) or np.any(v >= self.dims):
            return np.zeros(0, dtype=np.int32)
        key = ((v[0] * self.dims[1] + v[1]) * self.dims[2] + v[2]) * self.centres.shape[1] + sphere
        return self.entries[self.offsets[key] : self.offsets[key + 1]]

    def kernel_arrays(self):
        return (
            (self.origin, float(self.resolution), self.dims),
            self.offsets,
            self.entries,
            self.configurations,
            self.centres,
        )

    def summary(self) -> str:
        return (
            f"spatial hash ({self.robot_name}): {len(self.configurations)} configurations, voxels "
            f"{self.resolution} m ({'x'.join(map(str, self.dims))}), {len(self.entries)} entries, "
            f"{self.memory_bytes / 2**20:.1f} MiB, built in {self.build_seconds:.2f} s"
        )
