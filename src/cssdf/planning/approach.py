"""Starts and goals the sphere model calls colliding while the mesh checker calls them free.

Real goals sit a few mm from a shelf (the robometrics goals: 8-28 mm by the mesh checker, and inside
the conservative spheres for some). MoveIt's approach / retreat idea: plan to the nearest configuration
the field calls free at the margin, found by steps along the field's gradient, and join the last stretch
by a straight motion the exact checker verifies at 0.01 rad (``verify_path``, no certificate: the sphere
model would refuse it).
"""

from __future__ import annotations

import numpy as np

from .verify import verify_path

MAX_STEPS = 40
OVERSHOOT = 0.005  # rad past the margin per step: the field is only first-order accurate along a step
MAX_JOIN = 0.5  # rad: a longer join is no longer "the last stretch"


def field_free_nearby(validity, q: np.ndarray, margin: float) -> np.ndarray | None:
    """A configuration near ``q`` with ``phi >= margin`` inside the limits, or None."""
    lo, hi = validity.robot.lower.double().numpy(), validity.robot.upper.double().numpy()
    x = q.astype(np.float64).copy()
    for _ in range(MAX_STEPS):
        d, g = validity.clearance_and_gradient(x[None], cap=margin + 0.1)
        if d[0] >= margin and validity.states(x[None])[0]:
            return x
        n2 = float(g[0] @ g[0])
        if n2 < 1e-12:
            return None
        x = np.clip(x + (margin + OVERSHOOT - d[0]) * g[0] / n2, lo, hi)
    return None


def join(validity, checker, q: np.ndarray, margin: float, scene=None, points=None) -> tuple[np.ndarray | None, str]:
    """``(q_free, "")`` with the straight motion ``q -> q_free`` verified by the exact checker, or
    ``(None, reason)``."""
    q_free = field_free_nearby(validity, q, margin)
    if q_free is None:
        return None, "no field-free configuration found near it"
    if np.linalg.norm(q_free - q) > MAX_JOIN:
        return (
            None,
            f"the nearest field-free configuration found is {np.linalg.norm(q_free - q):.2f} rad away (> {MAX_JOIN})",
        )
    check = verify_path(checker, np.stack([q, q_free]), scene=scene, points=points, certify=False)
    if not check.ok:
        return None, f"the join to the field-free configuration is not free ({check.reason})"
    return q_free, ""
