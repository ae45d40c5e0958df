"""Starts and goals the search's sphere model refuses while the mesh checker calls them free.

Real goals sit a few mm from a shelf (the robometrics goals: 8-28 mm by the mesh checker, and inside
the conservative spheres, or within the search's clearance of them, for some). MoveIt's approach /
retreat idea: plan to a nearby state that keeps the clearance, and join the last stretch by a straight
motion shown free (``geometric_approach``).
"""

from __future__ import annotations

import numpy as np

from .verify import verify_path

MAX_JOIN = 0.5  # rad: a longer join is no longer "the last stretch"
APPROACH_RADII = (0.02, 0.05, 0.1, 0.2, 0.35, MAX_JOIN)  # rad: the shells searched, nearest first
APPROACH_SAMPLES = 256  # states per shell


def geometric_approach(
    search, checker, q: np.ndarray, clearance: float, seed: int | None, scene=None, points=None
) -> tuple[np.ndarray | None, str]:
    """For an end that is free by the exact checker but does not keep the search's ``clearance`` (m) on the
    sphere model: the nearest of random states on growing shells about it (``APPROACH_RADII``) that does,
    joined to it by a straight motion that is free -- on the sphere model (certified, margin 0) when the
    end's spheres are clear, else by the exact checker at 0.01 rad (``verify_path`` without certificate:
    the sphere model would refuse it). ``search``: the planner's ``SphereChecks``."""
    rng = np.random.default_rng(0 if seed is None else seed)  # as the search: seed None is seed 0
    lo, hi = search.model.lower, search.model.upper
    clear = bool(search.states(q[None], 0.0)[0])
    for r in APPROACH_RADII:
        d = rng.normal(size=(APPROACH_SAMPLES, len(q)))
        d *= (r * rng.uniform(0.5, 1.0, APPROACH_SAMPLES) / np.linalg.norm(d, axis=1))[:, None]
        cand = np.clip(q + d, lo, hi)
        ok = search.states(cand, clearance)
        for c in cand[ok][np.argsort(np.linalg.norm(cand[ok] - q, axis=1))]:
            if clear:
                if search.motion(q, c, 0.0):
                    return c, ""
            elif verify_path(checker, np.stack([q, c]), scene=scene, points=points, certify=False).ok:
                return c, ""
    return None, f"no state within {MAX_JOIN} rad keeps {clearance:.3f} m on the sphere model with a free join"
