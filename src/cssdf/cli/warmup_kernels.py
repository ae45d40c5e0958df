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
from ..planning.rrt import rrt_connect
from ..planning.sphere_checks import SphereChecks
from ..planning.timing import time_polyline, time_states
from ..scenes.primitives import Circle
from ..scenes.scene import scene_2d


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
    # the planners' sphere-model checks, proximity structure, RRTConnect and timing
    # (a circle on the straight line's sweep: the search, its connect and the shortcut all run)
    scene = scene_2d([Circle(5.5 * np.array([np.cos(0.5), np.sin(0.5)]), 0.3)])
    checks = SphereChecks(robot, scene.point_cloud(0.2), scene)
    a, b = np.array([0.0, 0.0]), np.array([1.0, 0.0])
    checks.states(np.stack([a, b]), 0.005)  # the one-thread path
    checks.states(np.tile(a, (64, 1)), 0.005)  # the threaded one
    checks.motion(a, b, 0.005)  # compiled before the search's clock starts
    path = rrt_connect(checks, a, b, 120.0, seed=0).path
    if path is None:  # pragma: no cover - a solvable problem: the search itself is broken
        raise RuntimeError("cssdf warmup: the planner's RRTConnect found no path on its warm-up problem")
    checks.segments_free(path)
    checks.distance_bounds(path, 0.1)
    checks.gaps(a, 0.1)  # the MPC's screen (control/screen.py)
    checks.proximity.near(np.zeros((1, 3)), np.ones(1))
    time_polyline(path, np.ones(2), np.ones(2), 0.05)
    time_states(path, np.ones(2), np.ones(2), 0.05)
    dt = time.perf_counter() - t0
    if not quiet:
        print(f"cssdf: kernels ready ({dt:.1f} s)", flush=True)
    return dt
