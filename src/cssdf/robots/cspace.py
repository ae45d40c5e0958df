"""``CSpace``: a robot's configuration space as the method uses it (paper eq. 1-4, §III-B)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class CSpace:
    """Shapes: ``(dof,)`` for the boxes, ``(dim,)`` for the virtual point; float64, read-only.

    - ``lower``, ``upper``: the joint limits; outside them ``d_s < 0`` (eq. 1).
    - ``extended_lower``, ``extended_upper``: ``[min(-pi, lower), max(pi, upper)]``, the paper's box for
      sampling and for normalising the network's input.
    - ``cap``: the extended box's diagonal, larger than any distance inside it: the finite stand-in for
      an infinite distance (labels ``+-cap``; ``-cap``: no free configuration exists).
    - ``virtual_point``: the point that stands for "no obstacle" (the workspace bounds' upper corner,
      which no sphere can reach): at it, eq. 3 is the self term alone.
    """

    lower: np.ndarray
    upper: np.ndarray
    extended_lower: np.ndarray
    extended_upper: np.ndarray
    cap: float
    virtual_point: np.ndarray

    @classmethod
    def of(cls, lower: np.ndarray, upper: np.ndarray, workspace_upper: np.ndarray) -> "CSpace":
        lo, hi = np.asarray(lower, np.float64).copy(), np.asarray(upper, np.float64).copy()
        ext_lo, ext_hi = np.minimum(-np.pi, lo), np.maximum(np.pi, hi)
        arrays = (lo, hi, ext_lo, ext_hi, np.asarray(workspace_upper, np.float64).copy())
        for a in arrays:
            a.setflags(write=False)
        return cls(lo, hi, ext_lo, ext_hi, float(np.linalg.norm(ext_hi - ext_lo)), arrays[4])
