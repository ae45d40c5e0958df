"""A compiled (numba) kernel for sphere positions without gradients.

``Robot.spheres`` uses it when no gradient is needed (numpy input, or torch input that does not
require grad on the CPU): one pass per configuration, parallel over the batch, writing straight into
the ``(B, S, 4)`` output. The torch path stays the reference and the differentiable one; tests check
that both agree.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange


@njit(parallel=True, fastmath=False, cache=True)
def sphere_kernel(q, parent, revolute, P_R, P_t, P_K, P_K2, axis, body, local, radius, out):  # pragma: no cover
    B, J = q.shape
    S = body.shape[0]
    for b in prange(B):
        R = np.empty((J, 3, 3), dtype=q.dtype)
        t = np.empty((J, 3), dtype=q.dtype)
        for i in range(J):
            th = q[b, i]
            # local rotation M = P_R R(theta) (Rodrigues), local translation P_t (+ slide)
            M = np.empty((3, 3), dtype=q.dtype)
            if revolute[i]:
                s, c1 = np.sin(th), 1.0 - np.cos(th)
                for r in range(3):
                    for k in range(3):
                        M[r, k] = P_R[i, r, k] + s * P_K[i, r, k] + c1 * P_K2[i, r, k]
            else:
                for r in range(3):
                    for k in range(3):
                        M[r, k] = P_R[i, r, k]
            lt0, lt1, lt2 = P_t[i, 0], P_t[i, 1], P_t[i, 2]
            if not revolute[i]:
                for r in range(3):
                    v = th * (P_R[i, r, 0] * axis[i, 0] + P_R[i, r, 1] * axis[i, 1] + P_R[i, r, 2] * axis[i, 2])
                    if r == 0:
                        lt0 += v
                    elif r == 1:
                        lt1 += v
                    else:
                        lt2 += v
            p = parent[i]
            if p < 0:
                for r in range(3):
                    for k in range(3):
                        R[i, r, k] = M[r, k]
                t[i, 0], t[i, 1], t[i, 2] = lt0, lt1, lt2
            else:
                for r in range(3):
                    for k in range(3):
                        R[i, r, k] = R[p, r, 0] * M[0, k] + R[p, r, 1] * M[1, k] + R[p, r, 2] * M[2, k]
                    t[i, r] = t[p, r] + R[p, r, 0] * lt0 + R[p, r, 1] * lt1 + R[p, r, 2] * lt2
        for s_ in range(S):
            j = body[s_]
            x, y, z = local[s_, 0], local[s_, 1], local[s_, 2]
            if j < 0:
                out[b, s_, 0], out[b, s_, 1], out[b, s_, 2] = x, y, z
            else:
                for r in range(3):
                    out[b, s_, r] = R[j, r, 0] * x + R[j, r, 1] * y + R[j, r, 2] * z + t[j, r]
            out[b, s_, 3] = radius[s_]


def chain_arrays(chain, dtype) -> tuple[np.ndarray, ...]:
    """The chain's constants in the kernel's layout."""
    J = chain.dof
    P_R = np.stack([j.T_parent_joint[:3, :3] for j in chain.joints]).astype(dtype)
    P_t = np.stack([j.T_parent_joint[:3, 3] for j in chain.joints]).astype(dtype)
    axis = np.stack([np.asarray(j.axis, float) for j in chain.joints]).astype(dtype)
    K = np.zeros((J, 3, 3))
    for i, a in enumerate(axis.astype(float)):
        K[i] = [[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]]
    P_K = np.einsum("jab,jbc->jac", P_R.astype(float), K)
    P_K2 = np.einsum("jab,jbc->jac", P_K, K)
    parent = np.array([j.parent for j in chain.joints], dtype=np.int64)
    revolute = np.array([j.kind == "revolute" for j in chain.joints])
    return parent, revolute, P_R, P_t, P_K.astype(dtype), P_K2.astype(dtype), axis
