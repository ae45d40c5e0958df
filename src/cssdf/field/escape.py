"""Escape estimate of the point term where a sphere holds the point (docs/query.md, "Escape estimate").

Inside the robot the network is at its weakest (held-out Panda points a sphere holds, within the
joint limits: gradient similarity 0.69, against 0.97 for free points), and there the answer has a
geometric certificate of its own: any configuration ``q_f`` in which no sphere holds p gives
``d_c(q, p) >= -|q - q_f|``. ``_cpu_escape`` searches for the nearest such ``q_f`` by SQP on the
projection problem; where it converges, the field answers ``min(-|q - q_f|, UB)`` (UB: culling.py's
certified upper bound) with the unit gradient towards ``q_f``, the value's derivative there. Where it
does not converge within the iterations the network answers as before.

One implementation (numba, CPU): the escape runs only for pairs a sphere holds, a handful per
configuration in practice, so the torch engine sends those pairs to it too, from any device.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from .._config import meta_section
from ..errors import InvalidInputError
from ..robots._fast_spheres import chain_arrays
from .culling import GAP_TOL

TARGET = 2.0 * GAP_TOL  # m: the SQP aims this far outside every sphere ...
ACCEPT = GAP_TOL  # ... and an iterate counts as free at this gap (float32 centres err by < GAP_TOL / 10)


@dataclass(frozen=True)
class Escape:
    """``iterations``: SQP steps (0: off, the default); ``step``: the largest step, rad. A model's JSON
    holds the values chosen for it on validation data (``experiments/ship.py``)."""

    iterations: int = 0
    step: float = 0.6

    def __post_init__(self) -> None:
        if not (isinstance(self.iterations, int) and self.iterations >= 0) or not self.step > 0:
            raise InvalidInputError(f"escape needs iterations >= 0 (an int) and step > 0, got {self}")

    @classmethod
    def from_meta(cls, meta: dict) -> "Escape":
        doc = meta_section(meta, "escape", {"iterations": int, "step": (int, float)}, "iterations (int) and step (number)")
        return cls(**doc) if doc else cls()

    def to_dict(self) -> dict:
        return {"iterations": self.iterations, "step": self.step}

    @property
    def on(self) -> bool:
        return self.iterations > 0


class EscapeSolver:
    """The robot's kinematics in the kernel's layout, packed once; ``__call__`` for pairs."""

    def __init__(self, robot, moving: torch.Tensor) -> None:
        parent, revolute, P_R, P_t, P_K, P_K2, axis = chain_arrays(robot.chain, np.float32)
        moving_np = moving.cpu().numpy().astype(np.int64)
        self.kin = (parent, revolute, P_R, P_t, P_K, P_K2, axis, robot.sphere_body.numpy().astype(np.int64),
                    robot.sphere_local.astype(np.float32), moving_np, robot.chain.ancestors())
        self.radius = robot.sphere_radius.numpy().astype(np.float32)[moving_np]
        self.moves = robot.moves_mask(torch.device("cpu")).numpy().astype(np.bool_)
        lo, hi = robot.cspace.extended_lower, robot.cspace.extended_upper
        self.lo, self.hi = lo.astype(np.float32), hi.astype(np.float32)
        self.dof = robot.dof

    def __call__(self, q: torch.Tensor, points: torch.Tensor, escape: Escape) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``q (M, dof)``, ``points (M, dim)`` (p inside a sphere) -> ``estimate (M,)`` (<= d_c; -inf where
        the search did not converge), ``direction (M, dof)`` (unit, towards the free configuration; 0
        where not found) and ``found (M,)``, on the inputs' device."""
        from ._cpu_escape import escape_batch  # numba compiles (or loads its cache) on first use

        M = q.shape[0]
        qn = np.ascontiguousarray(q.detach().cpu().numpy(), dtype=np.float32)
        pn = np.ascontiguousarray(points.detach().cpu().numpy(), dtype=np.float32)
        est, ok, direction = np.empty(M, np.float32), np.empty(M, np.bool_), np.empty((M, self.dof), np.float32)
        if M:
            escape_batch(qn, pn, self.kin, self.radius, self.moves, self.lo, self.hi, escape.iterations, float(escape.step),
                         TARGET, ACCEPT, est, ok, direction)
        dev = q.device
        return torch.from_numpy(est).to(dev), torch.from_numpy(direction).to(dev), torch.from_numpy(ok).to(dev)
