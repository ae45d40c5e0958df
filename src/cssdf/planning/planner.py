"""``cssdf.plan``: a start and a goal in, a verified trajectory out (docs/planning.md).

Methods:
- ``"sampling"``: our compiled RRTConnect + shortcut on the sphere model (planning/rrt.py on
  planning/sphere_checks.py: no network), timed time-optimally with rest at each vertex (planning/timing.py);
- ``"sampling+opt"``: that path optimised by the paper's objective without the safety term (``safety =
  0``, the paper's non-safe baseline);
- ``"safe-opt"`` (ours): optimised with the safety penalty from the field's values and gradients;
- ``"ompl:NAME"``: an OMPL planner under the exact checker, simplified by OMPL's simplifier, timed per edge.
Every result is verified by ``verify_path`` before ``success=True``; a failed check is repaired (the
optimisers: once more with four times the safety weight and twice the margin, then the verified sampling
path; sampling: replanned at twice the clearance), and never returned as a success.
"""

from __future__ import annotations

import math
import numbers
import time

import numpy as np
import torch

from ..errors import EndpointError, InvalidInputError, ShapeError
from ..field.distance_field import DistanceField
from ..robots.motion import densify, motion_limits
from ..scenes.scene import Scene
from .._arrays import joint_vector, real_array
from .ik.solver import ik
from ..scenes.primitives import Pose
from . import ompl_planners, spline
from .approach import geometric_approach
from .obstacles import cloud_proximity, exact_checker, planning_cell
from .optimize import OptimizerConfig, optimize
from .result import PlanResult
from .rrt import RRTOptions, rrt_connect
from .sphere_checks import SphereChecks
from .timing import time_polyline, time_states
from .validity import ExactValidity, FieldValidity
from .verify import verify_path

METHODS = ("sampling", "sampling+opt", "safe-opt")
MAX_STEP = 0.05  # rad between consecutive output waypoints
DEFAULT_MARGIN = 0.01  # rad: real goals sit 0.02-0.03 rad from a shelf (robometrics); a larger margin shuts them out
NEAR_PATH = 0.2  # m: the optimiser's penalty sees the points this close to the sampling path's spheres
REPAIRS = 2
EXACT_BOUND = 0.15  # m: how far the optimiser's sphere-model bound is exact (the Panda needs cap * lip = 0.15)


def methods() -> list[str]:
    return list(METHODS) + [f"ompl:{n}" for n in ompl_planners.PLANNERS]


SEED_MAX = 2**32 - 2  # OMPL's seed is a 32-bit unsigned int, and it is given seed + 1 (OMPL rejects 0)


def _check_arguments(field, method: str, margin: float, time_limit: float, seed, config, scene) -> None:
    if not isinstance(field, DistanceField):
        raise InvalidInputError(f"field must be a cssdf DistanceField, got {type(field).__name__}")
    if not isinstance(method, str) or (
        method not in METHODS and not (method.startswith("ompl:") and method[5:] in ompl_planners.PLANNERS)
    ):
        raise InvalidInputError(f"unknown method {method!r}; valid: {', '.join(methods())}")
    if seed is not None and (
        isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or not 0 <= seed <= SEED_MAX
    ):
        raise InvalidInputError(f"seed must be None or an int in 0 .. {SEED_MAX}, got {seed!r}")
    if scene is not None and not isinstance(scene, Scene):
        raise InvalidInputError(
            f"scene must be a cssdf.Scene (Scene.from_yaml, Scene.benchmark) or None, got {type(scene).__name__}"
        )
    if config is not None and not isinstance(config, OptimizerConfig):
        raise InvalidInputError(
            f"config must be a cssdf.OptimizerConfig (e.g. OptimizerConfig(safety=1.0)), got {type(config).__name__}"
        )
    for name, v in (("margin", margin), ("time_limit", time_limit)):
        if (
            isinstance(v, bool)
            or not isinstance(v, (int, float))
            or not math.isfinite(v)
            or v < 0
            or (name == "time_limit" and v == 0)
        ):
            raise InvalidInputError(
                f"{name} must be a finite number {'> 0 (s)' if name == 'time_limit' else '>= 0 (rad)'}, got {v!r}"
            )


def plan(
    field,
    start,
    goal,
    points=None,
    *,
    scene=None,
    method: str = "safe-opt",
    margin: float = DEFAULT_MARGIN,
    time_limit: float = 5.0,
    seed: int | None = None,
    config: OptimizerConfig | None = None,
    rrt: RRTOptions | None = None,
    goal_frame: str | None = None,
) -> PlanResult:
    """Plan from ``start (dof,)`` to ``goal`` among ``points (N, dim)`` (the obstacle cloud in the
    robot's base frame; None or empty: no obstacles; rows with NaN or inf are dropped with an
    ``InputWarning``). ``goal``: a configuration ``(dof,)``, a goal set ``(K, dof)`` (the first reached in
    that order is planned to), or a ``cssdf.Pose`` of ``goal_frame`` (None: the robot's tool frame): its
    IK solutions (``cssdf.ik``: the field's distance kept ``>= margin`` where the pose allows, nearest to
    the start first) are the goal set. ``scene`` (a ``Scene``), when given, is what the output is verified
    against (else the cloud against the robot's meshes). ``margin`` (rad): the field clearance the
    optimisers keep; ``rrt``: the sampling stage's options (its clearance on the sphere model, m);
    ``time_limit`` (s) for the sampling stage, shared by a goal set's goals (each goal in turn gets an equal
    part of what is left); ``seed`` for its sampler
    (None: 0, so one call, one path). A start or goal outside the joint limits or in collision by the
    exact checker, or a pose with no collision-free IK solution, raises ``EndpointError`` (``which``:
    "start" or "goal"; a goal set: when every goal fails). ``info["goal"]`` is the goal reached."""
    t0 = time.perf_counter()
    _check_arguments(field, method, margin, time_limit, seed, config, scene)
    if rrt is not None and not isinstance(rrt, RRTOptions):
        raise InvalidInputError(f"rrt must be a cssdf RRTOptions or None, got {type(rrt).__name__}")
    robot = field.robot
    if scene is not None and scene.dim != robot.workspace_dim:
        raise InvalidInputError(f"scene '{scene.name}' is {scene.dim}-D, the robot's workspace {robot.workspace_dim}-D")
    q_s = joint_vector(start, robot.dof, "start")
    proximity = cloud_proximity(points, robot.workspace_dim, planning_cell(robot))
    ctx = _Context(
        field,
        exact_checker(robot),
        proximity,
        scene,
        method,
        float(margin),
        float(time_limit),
        None if seed is None else int(seed),
        config or OptimizerConfig(),
        rrt or RRTOptions(),
        motion_limits(robot),
    )
    reason = ctx.endpoint_reason(q_s)
    if reason:
        raise EndpointError("start", reason)
    goals = _goal_set(ctx, goal, q_s, points, goal_frame)
    failures: list[tuple[int, str]] = []
    shared = {k: v for k, v in ctx.info.items() if k in ("ik", "skipped_goals")}
    t_search = time.perf_counter()  # the goals share the search's limit (the checks' one-time set-up is not in it)
    for i, (k, q_g) in enumerate(goals):
        # the goals left share what is left: one hard goal does not use up the time of the others
        ctx.time_limit = (float(time_limit) - (time.perf_counter() - t_search)) / (len(goals) - i)
        if ctx.time_limit <= 0:
            failures.append((k, "no time left"))
            break
        ctx.info = ctx.fresh_info() | shared | {"goal_index": k, "goal": q_g.tolist()}  # this goal's own record
        try:
            waypoints, times, info = ctx.run(q_s, q_g)
        except _Failure as f:
            failures.append((k, str(f)))
            continue
        return PlanResult(True, waypoints, times, time.perf_counter() - t0, method, info)
    reason = failures[0][1] if len(goals) == 1 else "; ".join(f"goal {k}: {r}" for k, r in failures)
    elapsed = time.perf_counter() - t0
    return PlanResult(False, np.stack([q_s]), np.zeros(1), elapsed, method, ctx.info | {"reason": reason})


GOAL_SOLUTIONS = 4  # a pose goal's IK solutions planned to, nearest the start first


def _goal_set(ctx, goal, q_s: np.ndarray, points, goal_frame) -> list[tuple[int, np.ndarray]]:
    """``(index in the set, configuration)`` of the goals to try, in order (``plan``'s doc): the valid ones
    (``info["skipped_goals"]`` lists the others), or ``EndpointError`` when none is."""
    robot = ctx.field.robot
    if isinstance(goal, Pose):
        res = ik(
            ctx.field, goal, points, frame=goal_frame, scene=ctx.scene, margin=ctx.margin,
            max_solutions=GOAL_SOLUTIONS, near=q_s, seed=ctx.seed,
        )  # fmt: skip
        ctx.info["ik"] = dict(res.info, solutions=len(res.solutions))
        if not res.success:
            raise EndpointError("goal", f"a pose with no IK solution: {res.info['reason']}")
        return list(enumerate(res.solutions))
    if goal_frame is not None:
        raise InvalidInputError("goal_frame is for a pose goal (a cssdf.Pose); the goal given is joint values")
    g = real_array(goal, "goal", f"an array of {robot.dof} joint values, a (K, {robot.dof}) goal set or a cssdf.Pose")
    if g.shape == (4, 4) and np.allclose(g[3], [0, 0, 0, 1]) and np.allclose(g[:3, :3].T @ g[:3, :3], np.eye(3)):
        raise InvalidInputError("goal looks like a 4x4 pose: a pose goal is a cssdf.Pose (cssdf.Pose.from_matrix(T))")
    if g.ndim == 2:
        if len(g) == 0:
            raise ShapeError(f"goal set must hold at least one goal, got shape {g.shape}")
        goals = [joint_vector(row, robot.dof, f"goal {k}") for k, row in enumerate(g)]
    else:
        goals = [joint_vector(g, robot.dof, "goal")]
    reasons = [ctx.endpoint_reason(q) for q in goals]
    ok = [(k, q) for k, (q, r) in enumerate(zip(goals, reasons)) if not r]
    if not ok:
        raise EndpointError("goal", reasons[0] if len(goals) == 1 else f"every goal of the set fails: {reasons[0]}")
    if len(ok) < len(goals):
        ctx.info["skipped_goals"] = {k: r for k, r in enumerate(reasons) if r}
    return ok


class _Failure(Exception):
    pass


class _Context:
    def __init__(self, field, checker, proximity, scene, method, margin, time_limit, seed, config, rrt, limits) -> None:
        self.field, self.checker, self.scene = field, checker, scene
        self.proximity = proximity
        self.cloud = proximity.points[:, : field.robot.workspace_dim]  # float64: the certificate's own points
        self.method, self.margin, self.time_limit, self.seed = method, margin, time_limit, seed
        self.config, self.rrt, self.limits = config, rrt, limits
        robot = field.robot
        self.search = SphereChecks(robot, proximity, fixed_links=checker.fixed_links)
        # what the output is verified against: the scene's primitives when given, else the cloud
        self.judge = (
            SphereChecks(robot, None, scene, fixed_links=checker.fixed_links) if scene is not None else self.search
        )
        self.info: dict = self.fresh_info()

    @staticmethod
    def fresh_info() -> dict:
        """What one attempt (one goal of a set) records, from nothing."""
        return {"repairs": [], "approach": {"start": False, "goal": False}}

    # ---------------------------------------------------------------- checks
    def _obstacles(self) -> dict:
        return {"scene": self.scene} if self.scene is not None else {"points": self.cloud if len(self.cloud) else None}

    def _verify(self, waypoints: np.ndarray):
        t = time.perf_counter()
        check = verify_path(self.checker, waypoints, **self._obstacles(), checks=self.judge)
        self.info["verification"] = {
            "ok": check.ok,
            "reason": check.reason,
            "states_checked": check.states_checked,
            "segments_certified": check.segments_certified,
            "seconds": time.perf_counter() - t,
        }
        return check

    def endpoint_reason(self, q: np.ndarray) -> str:
        lo, hi = self.limits.lower, self.limits.upper
        if np.any(q < lo) or np.any(q > hi):
            bad = np.flatnonzero((q < lo) | (q > hi))
            return f"outside the joint limits (joint {', '.join(str(int(j)) for j in bad)})"
        if self.judge.states(q[None], 0.0)[0]:  # free on the conservative sphere model: free for the meshes too
            return ""
        exact = ExactValidity(self.checker, self.scene, self.cloud if self.scene is None else None)
        if not exact.states(q[None])[0]:
            self_hit = bool(np.asarray(self.checker.self_collision(q[None]))[0])
            return f"in collision by the exact checker ({'self-collision' if self_hit else 'obstacle'})"
        return ""

    # ---------------------------------------------------------------- pipeline
    def run(self, q_s: np.ndarray, q_g: np.ndarray):
        if self.method.startswith("ompl:"):
            return self._ompl(q_s, q_g)
        rrt = self.rrt
        for attempt in range(REPAIRS + 1):
            path = self._sampling_path(rrt, q_s, q_g)
            result = self._ours(path)
            if result is not None:
                return result
            if attempt == REPAIRS:
                break
            rrt = RRTOptions(**(vars(rrt) | {"clearance": 2 * rrt.clearance if rrt.clearance > 0 else 0.005}))
            self.info["repairs"].append(f"sampling path not verified: replanned at clearance {rrt.clearance:.3f} m")
        raise _Failure(self.info.get("reason_detail", "no verified path found"))

    def _sampling_path(self, rrt: RRTOptions, q_s: np.ndarray, q_g: np.ndarray) -> np.ndarray:
        t = time.perf_counter()
        ends = []
        for q, name in ((q_s, "start"), (q_g, "goal")):
            if self.search.states(q[None], rrt.clearance)[0]:
                ends.append(q)
                continue
            q_free, why = geometric_approach(
                self.search, self.checker, q, rrt.clearance, self.seed, **self._obstacles()
            )
            if q_free is None:
                raise _Failure(f"{name} is free by the exact checker but no nearby state keeps the clearance: {why}")
            self.info["approach"][name] = True
            ends.append(q_free)
        a, b = ends
        budget = self.time_limit - (time.perf_counter() - t)
        res = rrt_connect(self.search, a, b, max(budget, 1e-3), seed=self.seed, options=rrt)
        self.info["sampling"] = {
            "iterations": res.iterations,
            "nodes": res.nodes,
            "raw_nodes": res.raw_nodes,
            "seconds": time.perf_counter() - t,
        }
        if res.path is None:
            raise _Failure(
                f"RRTConnect found no path at clearance {rrt.clearance:.3f} m on the sphere model "
                f"in {self.time_limit} s"
            )
        self._ends = (q_s, q_g, a, b)
        return res.path

    def _assemble(self, middle_states: np.ndarray, middle_times: np.ndarray):
        """Approach joins (timed rest-to-rest) around the middle trajectory."""
        q_s, q_g, a, b = self._ends
        lim = self.limits
        parts, times, t0 = [], [], 0.0
        if not np.array_equal(a, q_s):
            s, t = time_polyline(np.stack([q_s, a]), lim.velocity, lim.acceleration, MAX_STEP)
            parts.append(s[:-1])
            times.append(t[:-1])
            t0 = t[-1]
        parts.append(middle_states)
        times.append(middle_times + t0)
        t0 += middle_times[-1]
        if not np.array_equal(b, q_g):
            s, t = time_polyline(np.stack([b, q_g]), lim.velocity, lim.acceleration, MAX_STEP)
            parts.append(s[1:])
            times.append(t[1:] + t0)
        return np.concatenate(parts), np.concatenate(times)

    def _clearance(self, near: np.ndarray, cap: float):
        """The optimiser's ``states -> (phi, grad)``: the field truncated at ``cap`` (rad), its network
        rows asked only for states that the sphere model cannot place ``cap`` from every point (the
        others get the self term alone)."""
        v = FieldValidity(self.field, near)
        self_only = FieldValidity(self.field, near[:0])
        # clearances exact to EXACT_BOUND only: above it the distance map's bound (planning/sphere_checks.py);
        # asking exactness out to cap * lip (0.5 m for planar2: 1.4 s a plan in the bound) made it the dearest step
        reach_m = min(cap * float(self.search.model.lip.max()), EXACT_BOUND)

        def clearance(x: np.ndarray):
            lb = self.search.distance_bounds(x, reach_m)
            close = lb < cap
            phi = np.empty(len(x))
            grad = np.zeros(x.shape)
            self.info["field_rows_states"] = self.info.get("field_rows_states", 0) + int(close.sum())
            if close.any():
                phi[close], grad[close] = v.clearance_and_gradient(x[close], cap=cap)
            if (~close).any():
                phi[~close], grad[~close] = self_only.clearance_and_gradient(x[~close], cap=cap)
            return phi, grad

        return clearance

    def _ours(self, path: np.ndarray):
        lim = self.limits
        states, times = time_polyline(path, lim.velocity, lim.acceleration, MAX_STEP)
        sampling = self._assemble(states, times)
        if self.method != "sampling":
            safe = self.method == "safe-opt"
            config = self.config if safe else _replace(self.config, safety=0.0)
            margin = self.margin
            near = self._near(path) if safe else None  # the penalty's cloud: built once for every attempt
            for attempt in range(2 if safe else 1):
                cap = margin + config.reach
                clearance = self._clearance(near, cap) if safe else None
                t = time.perf_counter()
                q, T, opt_info = optimize(path, lim, config, clearance=clearance, margin=margin)
                opt_info["seconds"] = time.perf_counter() - t
                self.info.setdefault("optimisation", []).append(opt_info)
                s, _ = spline.dense_states(q, T, np.zeros(len(q[0])), np.zeros(len(q[0])), MAX_STEP)
                s, tt = time_states(s, lim.velocity, lim.acceleration, MAX_STEP)
                w, tw = self._assemble(s, tt)
                self.info.setdefault("candidates", []).append(w)  # every optimised trajectory, verified or not
                check = self._verify(w)
                self.info.setdefault("optimised_verification", []).append(self.info["verification"])
                if check.ok:
                    return w, tw, self.info
                self.info["repairs"].append(
                    f"optimised trajectory failed verification ({check.reason}, segment {check.first_bad_segment})"
                )
                config = _replace(config, safety=4 * config.safety)
                margin = 2 * margin
            self.info["repairs"].append("fell back to the verified sampling path")
        w, tw = sampling
        check = self._verify(w)
        if check.ok:
            return w, tw, self.info
        self.info["reason_detail"] = f"the sampling path failed verification ({check.reason})"
        return None

    def _near(self, path: np.ndarray) -> np.ndarray:
        """The cloud's points within ``NEAR_PATH`` of a sphere along ``path``: a speed-up of the penalty
        only (the optimiser moves the path a little; what it returns is verified against everything)."""
        if not len(self.cloud):
            return self.cloud
        states, _ = densify(path, MAX_STEP)
        sph = self.field.robot.spheres_3d(torch.as_tensor(states, dtype=torch.float64)).reshape(-1, 4).numpy()
        idx = self.proximity.near(sph[:, :3], sph[:, 3] + NEAR_PATH)
        self.info["optimiser_points"] = int(len(idx))
        return self.cloud[idx]

    def _ompl(self, q_s: np.ndarray, q_g: np.ndarray):
        name = self.method[5:]
        validity = ExactValidity(self.checker, self.scene, self.cloud if self.scene is None else None)
        path, info = ompl_planners.solve(name, validity, q_s, q_g, self.time_limit, seed=self.seed, simplify=True)
        self.info["sampling"] = info | {"exact_states": validity.calls}
        if path is None:
            raise _Failure(f"{name} found no path in {self.time_limit} s ({info['status']})")
        w, tw = time_polyline(path, self.limits.velocity, self.limits.acceleration, MAX_STEP)
        check = self._verify(w)
        if not check.ok:
            raise _Failure(f"{name}'s path failed verification ({check.reason})")
        return w, tw, self.info


def _replace(config: OptimizerConfig, **kw) -> OptimizerConfig:
    return OptimizerConfig.from_dict(config.as_dict() | kw)
