"""OMPL's geometric planners over the joint box, with a cssdf validity judge (planning/validity.py).

The motion check is the judge's own (one batched call per edge: ``OMPL MotionValidator`` overridden),
not OMPL's state-by-state interpolation. ``PLANNERS`` is what the ompl 2.0.1 wheel has; the paper's
BiEST, EST, LazyPRM and PDST are not in it.
"""

from __future__ import annotations

import time

import numpy as np

from ..errors import InvalidInputError, MissingDependencyError

PLANNERS = (
    "RRTConnect",
    "RRT",
    "RRTstar",
    "InformedRRTstar",
    "SORRTstar",
    "BITstar",
    "AORRTC",
    "KPIECE1",
    "BKPIECE1",
    "LBKPIECE1",
    "PRM",
    "PRMstar",
    "FMT",
    "BFMT",
)
ANYTIME = frozenset(
    {"RRTstar", "InformedRRTstar", "SORRTstar", "BITstar", "AORRTC", "PRM", "PRMstar"}
)  # use the whole budget


def _ompl():
    try:
        from ompl import base as ob, geometric as og, util as ou
    except ImportError as exc:  # pragma: no cover - ompl is a dependency
        raise MissingDependencyError(
            "sampling-based planning needs the ompl package: pip install 'ompl==2.0.1'"
        ) from exc
    ou.setLogLevel(ou.LOG_NONE)
    return ob, og, ou


def _vector(state, dof: int) -> np.ndarray:
    return np.array([state[i] for i in range(dof)], dtype=np.float64)


def solve(
    name: str,
    validity,
    start: np.ndarray,
    goal: np.ndarray,
    time_limit: float,
    seed: int | None = None,
    simplify: bool = True,
) -> tuple[np.ndarray | None, dict]:
    """Plan from ``start`` to ``goal`` ``(dof,)`` with OMPL planner ``name`` under ``validity``; returns
    ``(waypoints (K, dof) or None, info)`` with ``info``: ``status``, ``solve_s``, ``simplify_s``.
    Anytime planners run until ``time_limit``; the others stop at their first exact solution."""
    if name not in PLANNERS:
        raise InvalidInputError(
            f"unknown OMPL planner '{name}'; available in the ompl 2.0.1 wheel: {', '.join(PLANNERS)}"
        )
    ob, og, ou = _ompl()
    if seed is not None:
        ou.RNG.setSeed(int(seed) + 1)  # OMPL rejects seed 0
    robot = validity.robot
    dof = robot.dof
    space = ob.RealVectorStateSpace(dof)
    bounds = ob.RealVectorBounds(dof)
    for i, (lo, hi) in enumerate(zip(robot.lower.double().numpy(), robot.upper.double().numpy())):
        bounds.setLow(i, float(lo))
        bounds.setHigh(i, float(hi))
    space.setBounds(bounds)
    si = ob.SpaceInformation(space)

    def valid(state) -> bool:
        return bool(validity.states(_vector(state, dof)[None])[0])

    class _Motion(ob.MotionValidator):
        def checkMotion(self, s1, s2, *rest):  # the (s1, s2, lastValid) overload is never used by these planners
            return validity.motion(_vector(s1, dof), _vector(s2, dof))

    si.setStateValidityChecker(valid)
    motion = _Motion(si)
    si.setMotionValidator(motion)
    si.setup()
    ss = og.SimpleSetup(si)
    s, g = space.allocState(), space.allocState()
    for i in range(dof):
        s[i], g[i] = float(start[i]), float(goal[i])
    ss.setStartAndGoalStates(s, g)
    if name in ANYTIME:
        ss.setOptimizationObjective(ob.PathLengthOptimizationObjective(si))
    planner = getattr(og, name)(si)
    ss.setPlanner(planner)
    t0 = time.perf_counter()
    status = ss.solve(float(time_limit))
    solve_s = time.perf_counter() - t0
    info = {
        "status": str(status.asString()) if hasattr(status, "asString") else str(status),
        "solve_s": solve_s,
        "simplify_s": 0.0,
    }
    if not ss.haveExactSolutionPath():
        return None, info
    if simplify:
        t1 = time.perf_counter()
        ss.simplifySolution(0.0)  # 0: OMPL's simplifyMax, a fixed number of rounds (a duration would be spent whole)
        info["simplify_s"] = time.perf_counter() - t1
    path = ss.getSolutionPath()
    out = np.stack([_vector(path.getState(i), dof) for i in range(path.getStateCount())])
    out[0], out[-1] = start, goal  # OMPL keeps them; exact copies guard against float round trips
    del ss, planner, motion, si  # nanobind: drop the C++ objects that hold the Python callbacks
    return out, info
