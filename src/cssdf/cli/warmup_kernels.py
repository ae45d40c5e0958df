"""``cssdf warmup``: compile every numba kernel once, into the on-disk cache (``_numba_cache.py``).

``make``'s install step runs it, so no query, test or demo pays the first compile. A user who installs
with pip pays it at the first query instead (or runs ``cssdf warmup`` once); the cache is keyed by the
kernels' source, so it is redone only after an edit or an upgrade.
"""

from __future__ import annotations

import time

import numpy as np

from ..field.distance_field import FIRST_COMPILE
from ..field.pretrained import load_field
from ..groundtruth.oracle import cspace_distance


def warm_up(quiet: bool = False) -> float:
    """Compiles (or loads from the cache) the field's and the oracle's kernels; returns the seconds spent."""
    t0 = time.perf_counter()
    if not quiet:
        print(f"cssdf: compiling the CPU kernels ({FIRST_COMPILE} the first time, then cached)", flush=True)
    field = load_field("planar2")
    field.warmup(quiet=True)  # the query engine, the reach filter, the separated minima
    robot = field.robot
    q = robot.sample_configurations(4).double().numpy()
    cspace_distance(robot, q, np.array([[3.0, 0.5], [-2.0, 1.0]]))  # the exact oracle's drivers
    dt = time.perf_counter() - t0
    if not quiet:
        print(f"cssdf: kernels ready ({dt:.1f} s)", flush=True)
    return dt
