"""What ``cssdf.ik`` returns."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class IKResult:
    """``success``: at least one solution within tolerance, inside the joint limits and free by the exact
    checker. ``solutions (M, dof)`` best first: those whose field distance is at least the margin first,
    then by joint distance to ``near`` (when given), else by field distance, largest first;
    ``position_error (M,)`` (m), ``orientation_error (M,)`` (rad; 0 for a position-only target),
    ``clearance (M,)`` the field's distance (rad, truncated a little above the margin; NaN at margin 0, where
    the sphere model decides), ``meets_margin
    (M,)`` bool. ``info``: ``reason`` on failure (``failure``: "unreachable" or "collision"), ``seeds`` run,
    ``converged`` seeds, ``pushed`` solutions moved off an obstacle along the pose's null space,
    ``seconds``."""

    success: bool
    solutions: np.ndarray
    position_error: np.ndarray
    orientation_error: np.ndarray
    clearance: np.ndarray
    meets_margin: np.ndarray
    info: dict = field(default_factory=dict)

    @property
    def best(self) -> np.ndarray:
        """``(dof,)``: the first solution (an ``IndexError`` naming the reason when there is none)."""
        if not len(self.solutions):
            raise IndexError(f"no IK solution: {self.info.get('reason', '')}")
        return self.solutions[0]
