"""Batched forward kinematics of a kinematic tree of revolute and prismatic joints, in torch.

The chain is described once (joint placements, axes, parents) and evaluated for whole batches of
configurations with a handful of (B, 3, 3) products per joint, so that 1e5 configurations cost tens of
milliseconds on a CPU. Everything is differentiable in ``q``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from ..errors import RobotModelError


@dataclass(frozen=True)
class JointSpec:
    """One actuated joint.

    ``T_parent_joint`` is the joint frame's placement in its parent joint's frame (4x4, at q = 0);
    ``parent`` is the index of the parent joint in the chain or -1 for the fixed base.
    """

    name: str
    kind: str  # "revolute" or "prismatic"
    axis: tuple[float, float, float]
    parent: int
    T_parent_joint: np.ndarray

    def __post_init__(self) -> None:
        if self.kind not in ("revolute", "prismatic"):
            raise RobotModelError(f"joint '{self.name}' has kind '{self.kind}', expected revolute or prismatic")
        if abs(np.linalg.norm(self.axis) - 1.0) > 1e-6:
            raise RobotModelError(f"joint '{self.name}' axis {self.axis} is not a unit vector")


def _skew(a: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


class Chain:
    """Forward kinematics ``q: (B, dof) -> (R_base_joint (B, J, 3, 3), t_base_joint (B, J, 3))``.

    Index 0..J-1 are the joints in topological order (parents before children); each transform is the
    joint frame after its own motion, so a point fixed to the joint's body maps as ``R @ x + t``.
    """

    def __init__(self, joints: list[JointSpec]) -> None:
        for i, j in enumerate(joints):
            if not -1 <= j.parent < i:
                raise RobotModelError(f"joint '{j.name}' has parent {j.parent}: joints must be in topological order")
        self.joints = list(joints)
        self.dof = len(joints)
        self._consts: dict[tuple[torch.dtype, torch.device], tuple[torch.Tensor, ...]] = {}

    def _constants(self, dtype: torch.dtype, device: torch.device) -> tuple[torch.Tensor, ...]:
        key = (dtype, device)
        if key not in self._consts:
            P_R = np.stack([j.T_parent_joint[:3, :3] for j in self.joints])
            P_t = np.stack([j.T_parent_joint[:3, 3] for j in self.joints])
            K = np.stack([_skew(np.asarray(j.axis, float)) for j in self.joints])
            axis = np.stack([np.asarray(j.axis, float) for j in self.joints])
            # Rodrigues: R(theta) = I + sin K + (1 - cos) K^2, pre-multiplied by the placement.
            P_K = P_R @ K
            P_K2 = P_K @ K
            as_t = lambda a: torch.as_tensor(a, dtype=dtype, device=device)  # noqa: E731
            self._consts[key] = (as_t(P_R), as_t(P_t), as_t(P_K), as_t(P_K2), as_t(axis))
        return self._consts[key]

    def forward(self, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``q: (B, dof)`` -> ``R (B, J, 3, 3)``, ``t (B, J, 3)`` of every joint frame in the base frame."""
        Rs, ts = self.forward_list(q)
        return torch.stack(Rs, 1), torch.stack(ts, 1)

    def forward_list(self, q: torch.Tensor) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
        """Like ``forward``, as per-joint lists of ``(B, 3, 3)`` and ``(B, 3)`` (no stacking copy).

        Every product has a constant right-hand side (placement, axis skew), so it runs as one
        ``(B * 3, 3) @ (3, 3)`` GEMM rather than B tiny batched products (measured 10x faster).
        """
        P_R, P_t, P_K, P_K2, axis = self._constants(q.dtype, q.device)
        B = q.shape[0]
        c, s = torch.cos(q), torch.sin(q)
        Rs: list[torch.Tensor] = []
        ts: list[torch.Tensor] = []
        for i, j in enumerate(self.joints):
            if j.parent < 0:
                M, MK, MK2 = (P_R[i].expand(B, 3, 3), P_K[i].expand(B, 3, 3), P_K2[i].expand(B, 3, 3))
                t = P_t[i].expand(B, 3)
            else:
                flat = Rs[j.parent].reshape(B * 3, 3)
                M = (flat @ P_R[i]).reshape(B, 3, 3)
                MK = (flat @ P_K[i]).reshape(B, 3, 3)
                MK2 = (flat @ P_K2[i]).reshape(B, 3, 3)
                t = ts[j.parent] + (flat @ P_t[i]).reshape(B, 3)
            if j.kind == "revolute":
                R = M + s[:, i, None, None] * MK + (1.0 - c[:, i, None, None]) * MK2
            else:
                R = M.contiguous()
                t = t + q[:, i, None] * (R @ axis[i])
            Rs.append(R)
            ts.append(t)
        return Rs, ts

    def ancestors(self) -> np.ndarray:
        """``(J, J)`` bool: ``A[i, k]`` when joint k moves joint i's body (k == i or k upstream of i)."""
        A = np.zeros((self.dof, self.dof), dtype=bool)
        for i, j in enumerate(self.joints):
            A[i, i] = True
            if j.parent >= 0:
                A[i] |= A[j.parent]
        return A

    def axes(self, dtype: torch.dtype, device: torch.device) -> torch.Tensor:
        """``(J, 3)`` joint axes in their own joint frames."""
        return self._constants(dtype, device)[4]
