"""The compiled CPU query engine (``_cpu_kernel``): packs a field's network, bounds and kinematics into
the kernel's arrays once, answers ``query`` for CPU tensors. Same rules and answers as query.py."""

from __future__ import annotations

import numpy as np
import torch

from ..robots._fast_spheres import chain_arrays
from concurrent.futures import ThreadPoolExecutor

from ._cpu_kernel import query_kernel
from ._cpu_net import RELU, SILU, SOFTPLUS
from .culling import GAP_TOL
from .escape import ACCEPT, TARGET

ACTIVATION_CODES = {"relu": RELU, "silu": SILU, "softplus": SOFTPLUS}
FIRST = 16  # points of smallest bound evaluated first (query.point_values)
PARALLEL_FROM = 8  # configurations: below this, handing slices to threads costs more than it saves
_POOL: dict[int, ThreadPoolExecutor] = {}


def _f32(t) -> np.ndarray:
    return np.ascontiguousarray(torch.as_tensor(t).detach().cpu().numpy(), dtype=np.float32)


class CompiledQuery:
    def __init__(self, field) -> None:
        net, bounds, robot = field.net, field.bounds, field.robot
        dof = net.dof
        parent, revolute, P_R, P_t, P_K, P_K2, axis = chain_arrays(robot.chain, np.float32)
        self.kin = (parent, revolute, P_R, P_t, P_K, P_K2, axis, robot.sphere_body.numpy().astype(np.int64),
                    robot.sphere_local.astype(np.float32), bounds.moving.cpu().numpy().astype(np.int64), robot.chain.ancestors())
        group_of = np.zeros(len(bounds.moving), dtype=np.int64)
        for k, members in enumerate(bounds.groups):
            group_of[members.cpu().numpy()] = k
        self.geo = (_f32(bounds.radius), _f32(bounds.inv_lip), np.float32(GAP_TOL), _f32(field._p_lower), _f32(field._p_upper),
                    *field.everywhere.arrays(),
                    group_of, _f32(bounds.group_radius), _f32(bounds.group_inv_lip), robot.moves_mask(torch.device("cpu")).numpy().astype(np.bool_))
        sb = field.self_bounds
        self.selfb = (sb.i.cpu().numpy().astype(np.int64), sb.j.cpu().numpy().astype(np.int64), _f32(sb.radius_sum), _f32(sb.inv_pair_lip),
                      _f32(sb.lower), _f32(sb.upper))
        fv = _f32(net.p_features(field.virtual_point[None].cpu().float())[0])
        self.qnet = (_f32(net.centre[:dof]), _f32(net.half[:dof]), _f32(net.Wq_t), fv)
        self.net = (_f32(net.centre[dof:]), _f32(net.half[dof:]), _f32(net.freqs), _f32(net.Wp_t), _f32(net.b0),
                    np.stack([_f32(W) for W in net.back]), np.stack([_f32(Wt) for Wt, _ in net.blocks]),  # (out, in), (in, out)
                    np.stack([_f32(b) for _, b in net.blocks]),
                    _f32(net.w_head), np.float32(net.b_head), ACTIVATION_CODES[net.act], bool(net.residual))
        self.dof = dof
        c64 = chain_arrays(robot.chain, np.float64)  # the GAP_TOL shell is decided in float64 (_centres64)
        self.exact = (c64[2], c64[3], c64[4], c64[5], c64[6], robot.sphere_local.astype(np.float64))
        self.box = (field.solver.lo, field.solver.hi)  # the escape's joint box (escape.py)
        self.field = field  # its blend and escape are read at every call (first_order.py, escape.py)

    def _blend(self) -> np.ndarray:
        b = self.field.blend
        return np.array([b.full, b.none, b.inside_full, b.inside_none], dtype=np.float32)

    def __call__(self, q32: torch.Tensor, pts: torch.Tensor, margin: float, cap: float, cull: bool, grad: bool):
        """``q32 (B, dof)``, ``pts (1|B, N, dim)`` float32 CPU -> distance ``(B,)``, index ``(B,)``,
        gradient ``(B, dof)`` (zeros without ``grad``) and the network rows spent."""
        q = np.ascontiguousarray(q32.numpy())
        p = np.ascontiguousarray(pts.numpy())
        B = q.shape[0]
        dist, idx = np.empty(B, np.float32), np.empty(B, np.int64)
        g, evaluated = np.zeros((B, self.dof), np.float32), np.zeros(B, np.int64)
        e = self.field.escape
        esc = (int(e.iterations), float(e.step), float(TARGET), float(ACCEPT), *self.box)
        rules = (float(margin), float(cap), bool(cull), FIRST, bool(grad), self._blend(), esc)
        args = (self.kin, self.geo, self.selfb, self.qnet, self.net, rules, self.exact)
        threads = min(torch.get_num_threads(), B // (PARALLEL_FROM // 2))
        if threads <= 1:
            query_kernel(q, p, *args, dist, idx, g, evaluated)
        else:  # contiguous slices of the batch on torch's thread count (the kernel releases the GIL)
            pool = _POOL.setdefault(threads, ThreadPoolExecutor(threads, thread_name_prefix="cssdf-query"))
            cuts = np.linspace(0, B, threads + 1).astype(int)
            jobs = [pool.submit(query_kernel, q[a:b], p if p.shape[0] == 1 else p[a:b], *args, dist[a:b], idx[a:b], g[a:b], evaluated[a:b])
                    for a, b in zip(cuts[:-1], cuts[1:])]
            for job in jobs:
                job.result()
        return torch.from_numpy(dist), torch.from_numpy(idx), torch.from_numpy(g), int(evaluated.sum())
