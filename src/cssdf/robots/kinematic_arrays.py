"""The robot's chain and spheres as flat arrays, in the layout every compiled (numba) kernel reads.

One factory, :meth:`KinematicArrays.from_robot`, builds them for the sphere kernel, the oracle and the
field's query kernel alike; kernels read fields by name (numba takes NamedTuples), so no kernel
indexes a positional slot whose meaning differs between callers.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class KinematicArrays(NamedTuple):
    """Per joint j (parents first): ``parent (J,)`` int64 (-1: the base), ``revolute (J,)`` bool,
    ``P_R (J, 3, 3)`` / ``P_t (J, 3)`` the joint's fixed placement in its parent, ``P_K`` / ``P_K2``
    ``P_R K`` and ``P_R K^2`` (K the axis' cross-product matrix: Rodrigues' formula), ``axis (J, 3)``,
    ``ancestors (J, J)`` bool (``[i, k]``: joint k moves joint i's body, k == i included). Per sphere s: ``body (S,)``
    int64 (the joint whose frame carries it, -1: fixed to the base), ``local (S, 3)`` its centre in that
    frame, ``radius (S,)``, ``moves (S, J)`` bool (joint j moves sphere s)."""

    parent: np.ndarray
    revolute: np.ndarray
    P_R: np.ndarray
    P_t: np.ndarray
    P_K: np.ndarray
    P_K2: np.ndarray
    axis: np.ndarray
    ancestors: np.ndarray
    body: np.ndarray
    local: np.ndarray
    radius: np.ndarray
    moves: np.ndarray

    @classmethod
    def from_robot(cls, robot, dtype) -> "KinematicArrays":
        """Floating arrays in ``dtype`` (np.float32 or np.float64); every array writable and contiguous
        (numba types read-only arrays apart, which would compile each kernel twice)."""
        chain = robot.chain
        J = chain.dof
        # the products are formed in float64 from the rounded P_R and axis: consistent with the
        # arrays the kernels read
        P_R = np.stack([j.T_parent_joint[:3, :3] for j in chain.joints]).astype(dtype)
        axis = np.stack([np.asarray(j.axis, float) for j in chain.joints]).astype(dtype)
        K = np.zeros((J, 3, 3))
        for i, a in enumerate(axis.astype(float)):
            K[i] = [[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]]
        P_K = np.einsum("jab,jbc->jac", P_R.astype(float), K)
        return cls(
            parent=np.array([j.parent for j in chain.joints], dtype=np.int64),
            revolute=np.array([j.kind == "revolute" for j in chain.joints]),
            P_R=P_R,
            P_t=np.stack([j.T_parent_joint[:3, 3] for j in chain.joints]).astype(dtype),
            P_K=P_K.astype(dtype),
            P_K2=np.einsum("jab,jbc->jac", P_K, K).astype(dtype),
            axis=axis,
            ancestors=np.array(chain.ancestors(), dtype=np.bool_),
            body=robot.sphere_body.numpy().astype(np.int64),
            local=np.array(robot.sphere_local, dtype=dtype),
            radius=robot.sphere_radius.numpy().astype(dtype),
            moves=np.array(robot.moves_mask().numpy(), dtype=np.bool_),
        )
