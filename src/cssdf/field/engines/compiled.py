"""The compiled CPU query engine (kernel.py): packs a field's network, bounds and kinematics into the
kernel's arrays once, answers ``query`` for CPU tensors. Same rules and answers as the torch engine."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np
import torch
from numba import typeof

from ...robots.kinematic_arrays import KinematicArrays
from ..rules.culling import FIRST_ROUND
from .kernel import FieldArrays, QueryRules, query_kernel
from .minima_kernel import minima_kernel

PARALLEL_FROM = 8  # configurations: below this, handing slices to threads costs more than it saves
# points: from this many, a batch too small for PARALLEL_FROM splits its cloud between two threads instead
# (measured: a second thread pays for itself once a query evaluates a few hundred network rows)
SPLIT_FROM = 2048
# the same for a cloud the reach filter has already cut (rules/reach.py): what is left is near the arm, so
# most of it is evaluated (Panda MPC rows at tau 0.35: ~120 rows of ~450 points left); measured on 444
# of the MPC's captured queries (docs/query.md, Reach filter): 9.74 -> 6.46 ms a query (512: 7.03 ms)
SPLIT_FILTERED_FROM = 128
_POOL: dict[int, ThreadPoolExecutor] = {}


def _in_slices(kernel, threads: int, B: int, args: tuple, batched: tuple) -> None:
    """``kernel(*args)`` over contiguous slices of the batch on ``threads`` threads (the kernels release
    the GIL); ``batched[k]``: ``args[k]`` has one row per configuration and is sliced with it."""
    pool = _POOL.setdefault(threads, ThreadPoolExecutor(threads, thread_name_prefix="cssdf-query"))
    cuts = np.linspace(0, B, threads + 1).astype(int)
    jobs = [
        pool.submit(kernel, *(v[a:b] if cut else v for v, cut in zip(args, batched)))
        for a, b in zip(cuts[:-1], cuts[1:])
    ]
    for job in jobs:
        job.result()


class CompiledQuery:
    def __init__(self, field) -> None:
        robot = field.robot
        self.arrays = FieldArrays(
            kin=KinematicArrays.from_robot(robot, np.float32),
            kin64=KinematicArrays.from_robot(robot, np.float64),  # the GAP_TOL shell is decided in float64
            culling=field.bounds.arrays(),
            classes=field.point_classes.arrays(),
            self_bounds=field.self_bounds.arrays(),
            net=field.net.arrays(field.virtual_point.cpu()),
        )
        self.dof = robot.dof
        self._entries: dict = {}  # the compiled kernels' entry points (_entry)
        self._params: dict = {}  # per-call packs by the settings they come from (a small query notices their cost)
        self.field = field  # its blend and escape are read at every call (rules/first_order.py, rules/escape.py)

    def __call__(
        self,
        q32: torch.Tensor,
        pts: torch.Tensor,
        grad: bool,
        cull: bool,
        max_distance: float = float("inf"),
        self_term: bool = True,
        filtered: bool = False,
    ):
        """``q32 (B, dof)``, ``pts (1|B, N, dim)`` float32 CPU -> distance ``(B,)``, index ``(B,)``,
        gradient ``(B, dof)`` (zeros without ``grad``) and the network rows spent; the field's margin,
        blend and escape as they are now. ``self_term=False``: eq. 4 over the points alone. ``filtered``:
        ``pts`` is the reach filter's selection (a smaller cloud splits between two threads)."""
        q = np.ascontiguousarray(q32.numpy())
        p = np.ascontiguousarray(pts.numpy())
        B = q.shape[0]
        dist, idx = np.empty(B, np.float32), np.empty(B, np.int64)
        g, evaluated = np.zeros((B, self.dof), np.float32), np.zeros(B, np.int64)
        per_call = self._per_call(bool(cull), bool(grad), float(max_distance), bool(self_term))
        kernel = self._entry(query_kernel, (q, p, *per_call, dist, idx, g, evaluated))
        threads = min(torch.get_num_threads(), B // (PARALLEL_FROM // 2))
        if (
            threads <= 1
            and p.shape[1] >= (SPLIT_FILTERED_FROM if filtered else SPLIT_FROM)
            and torch.get_num_threads() >= 2
        ):
            self._split_cloud(kernel, q, p, per_call, (dist, idx, g, evaluated))
        elif threads <= 1:
            kernel(q, p, *per_call, dist, idx, g, evaluated)
        else:
            outs = (dist, idx, g, evaluated)
            _in_slices(
                kernel,
                threads,
                B,
                (q, p, *per_call, *outs),
                (True, p.shape[0] > 1, *[False] * len(per_call), *[True] * len(outs)),
            )
        return torch.from_numpy(dist), torch.from_numpy(idx), torch.from_numpy(g), int(evaluated.sum())

    def minima(
        self,
        q32: torch.Tensor,
        pts: torch.Tensor,
        away: np.ndarray,
        separation: float,
        count: int,
        max_distance: float,
        grad: bool = True,
    ):
        """``q32 (B, dof)``, ``pts (1|B, N, dim)`` float32 CPU, ``away (B, dim)`` -> ``dist, idx (B, count)``,
        ``grad (B, count, dof)`` and the network rows spent: minima_kernel.py, the field's margin, blend
        and escape as they are now."""
        q = np.ascontiguousarray(q32.numpy())
        p = np.ascontiguousarray(pts.numpy())
        a = np.ascontiguousarray(away, dtype=np.float32)
        B = q.shape[0]
        dist, idx = np.empty((B, count), np.float32), np.empty((B, count), np.int64)
        g, evaluated = np.zeros((B, count, self.dof), np.float32), np.zeros(B, np.int64)
        per_call = self._per_call(True, bool(grad), float(max_distance), False)
        sep2 = float(separation) ** 2
        args = (q, p, a, sep2, int(count), *per_call, dist, idx, g, evaluated)
        kernel = self._entry(minima_kernel, args)
        threads = min(torch.get_num_threads(), B // (PARALLEL_FROM // 2))
        if threads <= 1:
            kernel(*args)
        else:
            _in_slices(
                kernel,
                threads,
                B,
                args,
                (True, p.shape[0] > 1, True, False, False, *[False] * len(per_call), *[True] * 4),
            )
        return dist, idx, g, int(evaluated.sum())

    def _split_cloud(self, kernel, q, p, per_call, out) -> None:
        """A small batch against a large cloud: the even and the odd points on two threads, each with its
        own culling, combined by eq. 4. Where both halves' answers are non-negative the union's is their
        minimum (ties to the lower point index, as one call would pick), bit for bit what one call gives:
        a row's network value does not depend on the rows evaluated with it. Configurations where a half
        answers a negative value (a collision: eq. 4 may take the max) are answered again on the whole
        cloud."""
        dist, idx, g, evaluated = out
        B = q.shape[0]
        halves = [np.ascontiguousarray(p[:, k::2]) for k in (0, 1)]
        parts = [
            (np.empty(B, np.float32), np.empty(B, np.int64), np.zeros((B, self.dof), np.float32), np.zeros(B, np.int64))
            for _ in halves
        ]
        pool = _POOL.setdefault(2, ThreadPoolExecutor(2, thread_name_prefix="cssdf-query"))
        for job in [pool.submit(kernel, q, h, *per_call, *part) for h, part in zip(halves, parts)]:
            job.result()
        (d0, i0, g0, e0), (d1, i1, g1, e1) = parts
        i0 = np.where(i0 >= 0, 2 * i0, i0)  # back to the cloud's indices (SELF and FAR stay)
        i1 = np.where(i1 >= 0, 2 * i1 + 1, i1)
        odd = (d1 < d0) | ((d1 == d0) & (i0 >= 0) & (i1 >= 0) & (i1 < i0))
        dist[:], idx[:], g[:] = np.where(odd, d1, d0), np.where(odd, i1, i0), np.where(odd[:, None], g1, g0)
        evaluated[:] = e0 + e1
        again = np.flatnonzero((d0 < 0) | (d1 < 0))
        if again.size:
            m = again.size
            d, i, gg, e = (
                np.empty(m, np.float32),
                np.empty(m, np.int64),
                np.zeros((m, self.dof), np.float32),
                np.zeros(m, np.int64),
            )
            kernel(
                np.ascontiguousarray(q[again]),
                p if p.shape[0] == 1 else np.ascontiguousarray(p[again]),
                *per_call,
                d,
                i,
                gg,
                e,
            )
            dist[again], idx[again], g[again] = d, i, gg
            evaluated[again] += e

    def _per_call(self, cull: bool, grad: bool, max_distance: float, with_self: bool = True) -> tuple:
        """The kernel's per-call packs for the field's settings now (rebuilt when one changes)."""
        f = self.field
        key = (f.margin, cull, grad, max_distance, with_self, f.blend, f.escape)
        packs = self._params.get(key)
        if packs is None:
            if len(self._params) > 64:
                self._params.clear()
            rules = QueryRules(float(f.margin), float(f.cap), cull, FIRST_ROUND, grad, max_distance, with_self)
            packs = self._params[key] = (self.arrays, rules, f.blend.params(), f.escape.params(f.robot))
        return packs

    def _entry(self, kernel, args: tuple):
        """``kernel``'s compiled entry point for these arguments' types. Calling the dispatcher types every
        argument at every call, and typing the packs (NamedTuples of ~60 arrays) costs more than a small
        query; the entry point only unboxes them. The argument types never change: the packs are fixed
        per field (their settings' types are fixed by ``QueryRules``, ``BlendParams``, ``EscapeParams``)
        and the callers make every array C-contiguous, writable, float32 or int64."""
        entry = self._entries.get(kernel.__name__)
        if entry is None:
            sig = tuple(typeof(a) for a in args)
            kernel.compile(sig)
            entry = self._entries[kernel.__name__] = kernel.overloads[sig].entry_point
        return entry
