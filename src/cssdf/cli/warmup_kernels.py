"""``cssdf warmup``: compile every numba kernel once, into the on-disk cache (``_numba_cache.py``).

``make``'s install step runs it, so no query, test or demo pays the first compile. A user who installs
with pip pays it at the first query instead (or runs ``cssdf warmup`` once); the cache is keyed by the
kernels' source, so it is redone only after an edit or an upgrade.

numba compiles on one thread, so the kernels are compiled in parts (``PARTS``), in as many processes at
once as there are CPUs; a part loads from the on-disk cache what another has compiled already.
"""

from __future__ import annotations

import multiprocessing
import os
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from ..data.generate import GenerateConfig, generate
from ..field.pretrained import load_field
from ..geometry.distance_grid import DistanceGrid
from ..groundtruth.brute_force import point_grid, self_grid
from ..groundtruth.oracle import cspace_distance, oracle_for, self_distance
from ..groundtruth.validation import adversarial_point_check
from ..planning.ik import _kernels as ik_kernels_module
from ..planning.baselines import CHOMPOptions, STOMPOptions, chomp, stomp
from ..planning.optimize import OptimizerConfig, optimize
from ..planning.rrt import rrt_connect
from ..robots.motion import motion_limits
from ..robots.kinematic_arrays import KinematicArrays
from ..robots.registry import load_robot
from ..planning.sphere_checks import SphereChecks
from ..planning.timing import time_polyline, time_states
from ..scenes.primitives import Circle
from ..scenes.scene import scene_2d


def field_kernels() -> float:
    """The query engine, the reach filter and the separated minima; returns the seconds spent."""
    t0 = time.perf_counter()
    load_field("planar2").warmup(quiet=True)
    return time.perf_counter() - t0


def oracle_kernels() -> float:
    """The exact oracle's drivers; returns the seconds spent."""
    t0 = time.perf_counter()
    robot = load_robot("planar2")
    q = robot.sample_configurations(4).double().numpy()
    cspace_distance(robot, q, np.array([[3.0, 0.5], [-2.0, 1.0]]))
    self_distance(robot, q)
    return time.perf_counter() - t0


def planning_kernels() -> float:
    """The planners' sphere-model checks, proximity structure, RRTConnect and timing, the MPC's screen;
    returns the seconds spent."""
    t0 = time.perf_counter()
    robot = load_robot("planar2")
    # a circle on the straight line's sweep: the search, its connect and the shortcut all run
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
    checks.proximity.clearances(np.zeros((2, 3)), np.ones(2), 0.1)
    time_polyline(path, np.ones(2), np.ones(2), 0.05)
    time_states(path, np.ones(2), np.ones(2), 0.05)
    limits = motion_limits(robot)  # the optimiser's compiled objective (the safety term is a run-time switch)
    optimize(path, limits, OptimizerConfig(max_iterations=1), clearance=lambda x: (np.ones(len(x)), np.zeros(x.shape)))
    ik_kernels(robot)
    return time.perf_counter() - t0


def ik_kernels(robot) -> None:
    """The IK's Levenberg-Marquardt and frame Jacobian (planning/ik/_kernels.py) on ``robot``'s tool frame."""
    kin = KinematicArrays.from_robot(robot, np.float64)
    f = robot.frames[robot.tool_frame]
    lo, hi = robot.lower.double().numpy(), robot.upper.double().numpy()
    seeds = np.tile(0.5 * (lo + hi), (2, 1))
    q, err, its = np.empty_like(seeds), np.empty((2, 2)), np.empty(2, np.int64)
    args = (f.body, f.placement, np.eye(3), np.ones(3), 0.2, lo, hi, 5, 1e-3, 1e-2, 1, q, err, its)
    ik_kernels_module.solve_seeds(seeds, kin, *args)
    jac, pose = np.empty((6, robot.dof)), np.empty((4, 4))
    ik_kernels_module.frame_jacobian(seeds[0], kin, f.body, f.placement, 0.2, jac, pose)


def data_kernels() -> float:
    """A tiny planar2 dataset (exact labels): the sampler, the spatial hash, the oracle's point and self
    distances, the robot's sphere and overlap kernels; returns the seconds spent."""
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        cfg = GenerateConfig(samples=64, shard_size=64, hash_configs=256)
        generate(load_robot("planar2"), tmp, cfg, progress=False)
    return time.perf_counter() - t0


def baseline_kernels() -> float:
    """The optimisation baselines' distance grid and sphere-cost kernels (CHOMP and STOMP, two iterations
    each on planar2); returns the seconds spent."""
    t0 = time.perf_counter()
    robot = load_robot("planar2")
    scene = scene_2d([Circle(np.array([4.0, 0.0]), 0.5)])
    grid = DistanceGrid.from_scene(scene, np.array([[2.0, -2.0], [6.0, 2.0]]), 0.1)
    a, b = np.array([-0.5, 0.0]), np.array([0.5, 0.0])
    chomp(robot, a, b, grid, CHOMPOptions(iterations=2))
    stomp(robot, a, b, grid, STOMPOptions(iterations=2, rollouts=2))
    return time.perf_counter() - t0


def validation_kernels() -> float:
    """The oracle's checks (the adversarial search, the brute-force grids the oracle experiments compare
    with); returns the seconds spent."""
    t0 = time.perf_counter()
    robot = load_robot("planar2")
    q = robot.sample_configurations(2).double().numpy()
    adversarial_point_check(oracle_for(robot), q, np.array([[3.0, 0.5, 0.0], [-2.0, 1.0, 0.0]]), samples=8)
    point_grid(robot, np.array([3.0, 0.5]), 4)
    self_grid(robot, 4)
    return time.perf_counter() - t0


# every kernel with an empty cache, as measured (2 processes on a 2-core machine: 197-285 s; the parts about 140-170,
# 100-120, 90-110, 45-55 and 5 s in the order of ``PARTS``)
WARMUP_TIME = "about 3-5 min on 2 cores"

# longest first: two processes take the first two, the one that ends first the next
PARTS = (oracle_kernels, field_kernels, planning_kernels, validation_kernels, data_kernels, baseline_kernels)


def warm_up(quiet: bool = False, processes: int | None = None, parts: tuple = PARTS) -> float:
    """Compiles (or loads from the cache) every kernel: ``parts`` (module-level functions returning the
    seconds they spent) in up to ``processes`` processes at once (default: one per part, at most the
    CPUs); returns the wall-clock seconds spent."""
    t0 = time.perf_counter()
    if not quiet:
        print(f"cssdf: compiling the CPU kernels ({WARMUP_TIME} the first time, then cached)", flush=True)
    n = min(len(parts), processes or os.cpu_count() or 1)
    if n <= 1:
        spent = [part() for part in parts]
    else:
        # spawn: a fresh interpreter per part (a forked one would share this process's threads and state)
        with ProcessPoolExecutor(n, mp_context=multiprocessing.get_context("spawn")) as pool:
            spent = [job.result() for job in [pool.submit(part) for part in parts]]
    dt = time.perf_counter() - t0
    if not quiet:
        said = ", ".join(f"{p.__name__} {s:.0f} s" for p, s in zip(parts, spent))
        print(f"cssdf: kernels ready ({dt:.1f} s; {said})", flush=True)
    return dt
