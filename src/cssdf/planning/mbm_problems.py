"""MotionBenchMaker's own Panda problems: its scene variations, its IK goal queries, its sensor clouds.

``make_mbm_problems(field, scene, samples, seed)`` draws, per sample ``i`` (its generator
``default_rng([seed, i])``, so a problem file names its scene by ``(scene, seed, i)`` and is rebuilt
exactly, scenes/problem.py):
1. a scene of the variation (``MBMConfig.sample_scene``, scenes/motion_bench_maker.py);
2. the start: ``robots_panda.yaml``'s state, or where the queries give start queries (``table_under_pick``)
   one of them drawn and solved like a goal; a start in collision with the drawn scene discards the sample
   (MotionBenchMaker does the same);
3. the goal: one goal query and object drawn, the tip frame's pose solved by ``cssdf.ik`` at the query's
   tolerances (scenes/motion_bench_maker.py: half its smallest position side, its smallest angle) against
   the drawn scene's primitives (every solution free by the exact checker), up to ``GOAL_SOLUTIONS``
   distinct solutions, nearest the start first; a pose with no collision-free solution in ``IK_SEEDS``
   seeds discards the sample (MotionBenchMaker's IK gives up after 200 attempts).
The planner's cloud is the scene as the sensor file's cameras see it (``Problem.points()``); the judge is
the drawn scene. MotionBenchMaker also keeps only samples its planner solves in 60 s; here a sample no
method solves stays in the set and counts against every method.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import UnsatisfiableProblemsError
from ..scenes.motion_bench_maker import TIP_FRAME, MBMConfig
from ..scenes.problem import Problem
from .ik.solver import ik
from .obstacles import exact_checker
from .validity import ExactValidity

GOAL_SOLUTIONS = 4
IK_SEEDS = 200
MAX_DRAWS = 20  # draws per problem kept, at most, before the set is declared unsatisfiable


def make_mbm_problems(field, scene: str, samples: int, seed: int = 0, progress=None) -> list[Problem]:
    """``samples`` problems of MotionBenchMaker scene ``scene`` (module doc); ``progress(i, kept)`` is told
    of every draw."""
    cfg = MBMConfig.load(scene)
    robot = field.robot
    checker = exact_checker(robot)
    out: list[Problem] = []
    i = 0
    while len(out) < samples:
        if i >= MAX_DRAWS * samples:
            raise UnsatisfiableProblemsError(
                f"{scene}: {len(out)} problems from {i} draws ({MAX_DRAWS} a problem at most): its queries are "
                "rarely reachable without collision"
            )
        rng = np.random.default_rng([int(seed), i])
        world, objects = cfg.sample_scene(rng)
        problem = _draw(field, cfg, world, objects, rng, ExactValidity(checker, world), f"{scene}/{i}")
        if problem is not None:
            out.append(Problem(**{**problem, "source": {"motion_bench_maker": scene, "seed": int(seed), "sample": i}}))
        i += 1
        if progress is not None:
            progress(i, len(out))
    return out


def _solve(field, q, world, near, rng, max_solutions):
    return ik(
        field, q.pose, scene=world, frame=TIP_FRAME, seeds=IK_SEEDS, position_tol=max(q.position_tol, 5e-5),
        orientation_tol=max(q.orientation_tol, 1e-3), max_solutions=max_solutions, near=near,
        seed=int(rng.integers(0, 2**31)),
    )  # fmt: skip


def _draw(field, cfg: MBMConfig, world, objects, rng, exact: ExactValidity, name: str) -> dict | None:
    if cfg.start_queries:
        starts = cfg.start_poses(objects)
        r = _solve(field, starts[int(rng.integers(len(starts)))], world, cfg.start, rng, 1)
        if not r.success:
            return None
        start = r.best
    else:
        start = cfg.start
        if not exact.states(start[None])[0]:
            return None
    goals = cfg.goal_poses(objects)
    q = goals[int(rng.integers(len(goals)))]
    r = _solve(field, q, world, start, rng, GOAL_SOLUTIONS)
    if not r.success:
        return None
    x, y, z, w = _quaternion_xyzw(q.pose.rotation)
    pose = {
        "frame": TIP_FRAME,
        "query": q.name,
        "position_xyz": q.pose.position.tolist(),
        "quaternion_wxyz": [w, x, y, z],
        "position_tol": q.position_tol,
        "orientation_tol": q.orientation_tol,
    }
    return {"name": name, "robot": field.robot.name, "start": start, "goals": r.solutions, "scene": world,
            "goal_pose": pose}  # fmt: skip


def _quaternion_xyzw(R: np.ndarray) -> np.ndarray:
    return Rotation.from_matrix(R).as_quat()
