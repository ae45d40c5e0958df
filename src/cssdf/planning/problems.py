"""The planning experiment's problems (``cssdf.Problem``), drawn by seed; every planner sees them alike,
through one JSON problem file (``scenes/problem.py``).

- ``planar2``: seeded random scenes of circular obstacles in the paper's 12 x 12 m workspace (radii
  ``CIRCLE_RADII`` m, centres kept ``BASE_CLEAR`` m beyond the base so the arm is not walled in), start
  and goal free by the exact checker, the straight line between them colliding.
- ``panda``: the shipped MotionBenchMaker scenes (``Scene.benchmark``) with seeded start / goal pairs --
  start free by ``START_CLEARANCE``, goal ``GOAL_CLEARANCE`` from the nearest obstacle by the mesh
  checker (real goals sit a few mm to cm from a shelf), the straight line colliding -- plus the five
  robometrics demo problems, each at the goal IK solution the mesh checker gives the most clearance.
  MotionBenchMaker's own problems (its variations, IK goal queries and sensor clouds) are drawn by
  planning/mbm_problems.py; these seeded pairs are the joint-space set of results/planning_panda.md.
"""

from __future__ import annotations

import numpy as np
import torch

from ..errors import InvalidInputError
from ..geometry.checker import ExactChecker
from ..robots.motion import densify
from ..robots.registry import load_robot
from ..scenes.benchmarks import scene_names
from ..scenes.primitives import Circle
from ..scenes.problem import Problem, load_problems
from ..scenes.scene import Scene, scene_2d
from .validity import ExactValidity

CIRCLE_RADII = (0.4, 1.2)
BASE_CLEAR = 1.0
PLANAR_SPACING = 0.1  # m between cloud points on the circles
PANDA_SPACING = 0.03  # m between cloud points on the primitives
START_CLEARANCE = 0.02  # m
GOAL_CLEARANCE = (0.005, 0.03)  # m
LINE_RESOLUTION = 0.01  # rad: the straight line is judged at this resolution


def _line_collides(validity, a: np.ndarray, b: np.ndarray) -> bool:
    states, _ = densify(np.stack([a, b]), LINE_RESOLUTION)
    return not validity.states(states).all()


def _planar_components(robot, validity, cells: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The free C-space of a 2-joint robot on a ``cells x cells`` grid: component labels (0: colliding),
    and the grid's axes."""
    from scipy.ndimage import label

    lo, hi = robot.lower.double().numpy(), robot.upper.double().numpy()
    a0, a1 = np.linspace(lo[0], hi[0], cells), np.linspace(lo[1], hi[1], cells)
    grid = np.stack(np.meshgrid(a0, a1, indexing="ij"), -1).reshape(-1, 2)
    free = validity.states(grid).reshape(cells, cells)
    labels, _ = label(free)
    return labels, a0, a1


def planar_problems(robot, checker, n: int, seed: int = 0) -> list[Problem]:
    """Start and goal are drawn in the same free component of a 256 x 256 grid of C-space (so that
    almost every problem is solvable: a 2-D scene of several circles often cuts the free space apart)."""
    rng = np.random.default_rng(seed)
    out: list[Problem] = []
    while len(out) < n:
        k = int(rng.integers(4, 9))
        circles = []
        while len(circles) < k:
            r = rng.uniform(*CIRCLE_RADII)
            c = rng.uniform(-6 + r, 6 - r, size=2)
            if np.linalg.norm(c) > r + BASE_CLEAR:
                circles.append([float(c[0]), float(c[1]), float(r)])
        spec = {"circles": circles}
        scene = scene_2d([Circle(np.array(c[:2]), c[2]) for c in circles])
        v = ExactValidity(checker, scene=scene)
        labels, a0, a1 = _planar_components(robot, v, 256)
        q = robot.sample_configurations(256, torch.Generator().manual_seed(int(rng.integers(1 << 31)))).double().numpy()
        q = q[v.states(q)]
        comp = labels[np.abs(a0[None] - q[:, :1]).argmin(1), np.abs(a1[None] - q[:, 1:]).argmin(1)]
        for i in range(len(q)):
            j = np.flatnonzero((comp == comp[i]) & (comp > 0) & (np.arange(len(q)) > i))
            hit = next((int(x) for x in j if _line_collides(v, q[i], q[x])), None)
            if hit is not None:
                out.append(Problem.from_source(f"planar2/{len(out)}", "planar2", q[i], q[hit], spec, PLANAR_SPACING))
                break
    return out


def panda_problems(robot, checker, per_scene: int, seed: int = 0, scenes: list[str] | None = None) -> list[Problem]:
    rng = np.random.default_rng(seed)
    out: list[Problem] = []
    for name in scenes or scene_names():
        scene = Scene.benchmark(name)
        v = ExactValidity(checker, scene=scene)
        starts, goals = [], []
        while len(starts) < per_scene or len(goals) < per_scene:
            q = (
                robot.sample_configurations(512, torch.Generator().manual_seed(int(rng.integers(1 << 31))))
                .double()
                .numpy()
            )
            q = q[~np.asarray(checker.self_collision(q))]
            d = np.asarray(checker.min_distance(q, scene))
            starts += list(q[d >= START_CLEARANCE])
            goals += list(q[(d >= GOAL_CLEARANCE[0]) & (d <= GOAL_CLEARANCE[1])])
        k = 0
        for s in starts:
            for j, g in enumerate(goals):
                if _line_collides(v, s, g):
                    out.append(Problem(f"{name}/{k}", "panda", s, g, scene, PANDA_SPACING, {"benchmark": name}))
                    goals.pop(j)
                    k += 1
                    break
            if k == per_scene:
                break
    for i, p in enumerate(load_problems("robometrics-demo")):
        d = np.asarray(checker.min_distance(p.goals, p.scene))
        best = p.goals[int(np.argmax(d))]  # the IK solution with the most clearance
        out.append(Problem(f"robometrics/{i}", "panda", p.start, best, p.scene, PANDA_SPACING, p.source))
    return out


def make_problems(robot_name: str, n: int, seed: int = 0) -> list[Problem]:
    robot = load_robot(robot_name)
    checker = ExactChecker(robot)
    if robot_name == "planar2":
        return planar_problems(robot, checker, n, seed)
    if robot_name == "panda":
        per_scene = max(1, int(np.ceil((n - 5) / len(scene_names()))))
        return panda_problems(robot, checker, per_scene, seed)
    raise InvalidInputError(f"planning problems exist for planar2 and panda, not '{robot_name}'")
