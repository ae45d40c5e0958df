"""``cssdf.plan``: a start and a goal in, a verified trajectory out (docs/planning.md).

Methods:
- ``"sampling"``: OMPL RRTConnect under the field at ``margin`` (planning/validity.py), shortcut by the
  same check, timed rest-to-rest per edge (planning/retime.py);
- ``"sampling+opt"``: that path optimised by the paper's objective without the safety term (``safety =
  0``, the paper's non-safe baseline);
- ``"safe-opt"`` (ours): optimised with the safety penalty from the field's values and gradients;
- ``"ompl:NAME"``: an OMPL planner under the exact checker, simplified by OMPL's simplifier, timed per edge.
Every result is verified by ``verify_path`` before ``success=True``; a failed check is repaired (the
optimisers: once more with four times the safety weight and twice the margin, then the verified sampling
path; sampling: replanned at twice the margin), and never returned as a success.
"""

from __future__ import annotations

import math
import numbers
import time

import numpy as np
import torch

from .._arrays import as_points, joint_vector
from ..errors import InvalidInputError
from ..field.distance_field import DistanceField
from ..geometry.checker import ExactChecker
from ..robots.motion import densify, motion_limits
from . import ompl_planners, retime, spline
from ..scenes.scene import Scene
from .approach import join
from .optimize import OptimizerConfig, optimize
from .result import PlanResult
from .shortcut import partial_shortcut, shortcut
from .validity import ExactValidity, FieldValidity
from .verify import verify_path

METHODS = ("sampling", "sampling+opt", "safe-opt")
MAX_STEP = 0.05  # rad between consecutive output waypoints
DEFAULT_MARGIN = 0.01  # rad: real goals sit 0.02-0.03 rad from a shelf (robometrics); a larger margin shuts them out
NEAR_PATH = 0.2  # m: the optimiser's penalty sees the points this close to the sampling path's spheres
REPAIRS = 2
SHORTCUTS = 20  # random partial shortcuts after the vertex pass (one motion check, one or two field calls, each)
_CHECKERS: dict[int, object] = {}


def methods() -> list[str]:
    return list(METHODS) + [f"ompl:{n}" for n in ompl_planners.PLANNERS]


def _checker(robot):
    key = id(robot)
    if key not in _CHECKERS:
        _CHECKERS[key] = ExactChecker(robot)
    return _CHECKERS[key]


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
) -> PlanResult:
    """Plan from ``start`` to ``goal`` ``(dof,)`` among ``points (N, dim)`` (the obstacle cloud in the
    robot's base frame; None or empty: no obstacles). ``scene`` (a ``Scene``), when given, is what the
    output is verified against (else the cloud against the robot's meshes). ``margin`` (rad): the field
    clearance our methods keep; ``time_limit`` (s) for the sampling stage; ``seed`` for OMPL's sampler."""
    t0 = time.perf_counter()
    _check_arguments(field, method, margin, time_limit, seed, config, scene)
    robot = field.robot
    q_s, q_g = joint_vector(start, robot.dof, "start"), joint_vector(goal, robot.dof, "goal")
    cloud = (
        np.zeros((0, robot.workspace_dim), np.float32)
        if points is None
        else as_points(points, robot.workspace_dim)[0].detach().cpu().numpy()
    )
    config = config or OptimizerConfig()
    checker = _checker(robot)
    ctx = _Context(
        field,
        checker,
        cloud,
        scene,
        method,
        float(margin),
        float(time_limit),
        None if seed is None else int(seed),
        config,
        motion_limits(robot),
    )
    try:
        waypoints, times, info = ctx.run(q_s, q_g)
    except _Failure as f:
        return PlanResult(
            False, np.stack([q_s]), np.zeros(1), time.perf_counter() - t0, method, ctx.info | {"reason": str(f)}
        )
    return PlanResult(True, waypoints, times, time.perf_counter() - t0, method, info)


class _Failure(Exception):
    pass


class _Context:
    def __init__(self, field, checker, cloud, scene, method, margin, time_limit, seed, config, limits) -> None:
        self.field, self.checker, self.cloud, self.scene = field, checker, cloud, scene
        self.method, self.margin, self.time_limit, self.seed, self.config, self.limits = (
            method,
            margin,
            time_limit,
            seed,
            config,
            limits,
        )
        self.info: dict = {"repairs": [], "approach": {"start": False, "goal": False}}

    # ---------------------------------------------------------------- checks
    def _verify(self, waypoints: np.ndarray):
        obstacles = (
            {"scene": self.scene} if self.scene is not None else {"points": self.cloud if len(self.cloud) else None}
        )
        t = time.perf_counter()
        check = verify_path(self.checker, waypoints, **obstacles)
        self.info["verification"] = {
            "ok": check.ok,
            "reason": check.reason,
            "states_checked": check.states_checked,
            "segments_certified": check.segments_certified,
            "seconds": time.perf_counter() - t,
        }
        return check

    def _endpoint_reason(self, q: np.ndarray, name: str) -> str:
        exact = ExactValidity(self.checker, self.scene, self.cloud if self.scene is None else None)
        lo, hi = self.limits.lower, self.limits.upper
        if np.any(q < lo) or np.any(q > hi):
            return f"{name} is outside the joint limits"
        if not exact.states(q[None])[0]:
            self_hit = bool(np.asarray(self.checker.self_collision(q[None]))[0])
            return f"{name} is in collision by the exact checker ({'self-collision' if self_hit else 'obstacle'})"
        return ""

    # ---------------------------------------------------------------- pipeline
    def run(self, q_s: np.ndarray, q_g: np.ndarray):
        for q, name in ((q_s, "start"), (q_g, "goal")):
            reason = self._endpoint_reason(q, name)
            if reason:
                raise _Failure(reason)
        if self.method.startswith("ompl:"):
            return self._ompl(q_s, q_g)
        margin = self.margin
        for attempt in range(REPAIRS + 1):
            validity = FieldValidity(self.field, self.cloud, margin)
            path = self._sampling_path(validity, q_s, q_g)
            result = self._ours(validity, path) if path is not None else None
            if result is not None:
                return result
            margin = 2 * margin if margin > 0 else 0.01
            self.info["repairs"].append(f"sampling path not verified: replanned at margin {margin:.3f}")
        raise _Failure(self.info.get("reason_detail", "no verified path found"))

    def _sampling_path(self, validity: FieldValidity, q_s: np.ndarray, q_g: np.ndarray) -> np.ndarray | None:
        head, tail = [], []
        a, b = q_s, q_g
        for q, name, side in ((q_s, "start", head), (q_g, "goal", tail)):
            if validity.states(q[None])[0]:
                continue
            q_free, why = join(
                validity,
                self.checker,
                q,
                validity.margin,
                scene=self.scene,
                points=self.cloud if self.scene is None else None,
            )
            if q_free is None:
                raise _Failure(
                    f"{name} is free by the exact checker but the field (sphere model) calls it colliding, and {why}"
                )
            self.info["approach"][name] = True
            side.append(q_free)
            if name == "start":
                a = q_free
            else:
                b = q_free
        t = time.perf_counter()
        path, ompl_info = ompl_planners.solve(
            "RRTConnect", validity, a, b, self.time_limit, seed=self.seed, simplify=False
        )
        self.info["sampling"] = ompl_info
        if path is None:
            raise _Failure(
                f"RRTConnect found no path under the field at margin {validity.margin:.3f} in {self.time_limit} s"
            )
        path = shortcut(path, validity.motion)
        path = partial_shortcut(path, validity.motion, SHORTCUTS, np.random.default_rng(self.seed))
        self.info["sampling"]["seconds"] = time.perf_counter() - t
        self.info["field_queries"] = validity.calls
        self._ends = (q_s, q_g, a, b)
        return path

    def _assemble(self, middle_states: np.ndarray, middle_times: np.ndarray):
        """Approach joins (timed rest-to-rest) around the middle trajectory."""
        q_s, q_g, a, b = self._ends
        lim = self.limits
        parts, times, t0 = [], [], 0.0
        if not np.array_equal(a, q_s):
            s, t = retime.sample_polyline(np.stack([q_s, a]), lim.velocity, lim.acceleration, MAX_STEP)
            parts.append(s[:-1])
            times.append(t[:-1])
            t0 = t[-1]
        parts.append(middle_states)
        times.append(middle_times + t0)
        t0 += middle_times[-1]
        if not np.array_equal(b, q_g):
            s, t = retime.sample_polyline(np.stack([b, q_g]), lim.velocity, lim.acceleration, MAX_STEP)
            parts.append(s[1:])
            times.append(t[1:] + t0)
        return np.concatenate(parts), np.concatenate(times)

    def _ours(self, validity: FieldValidity, path: np.ndarray):
        lim = self.limits
        states, times = retime.sample_polyline(path, lim.velocity, lim.acceleration, MAX_STEP)
        sampling = self._assemble(states, times)
        if self.method != "sampling":
            safe = self.method == "safe-opt"
            config = self.config if safe else _replace(self.config, safety=0.0)
            margin = validity.margin
            near = self._near(path) if safe else None  # the penalty's cloud: built once for every attempt
            for attempt in range(2 if safe else 1):
                cap = margin + config.reach
                clearance = None
                if safe:
                    v = FieldValidity(self.field, near, margin)
                    clearance = lambda x, cap=cap, v=v: v.clearance_and_gradient(x, cap=cap)  # noqa: E731
                t = time.perf_counter()
                q, T, opt_info = optimize(path, lim, config, clearance=clearance, margin=margin)
                opt_info["seconds"] = time.perf_counter() - t
                self.info.setdefault("optimisation", []).append(opt_info)
                s, tt = spline.dense_states(q, T, np.zeros(len(q[0])), np.zeros(len(q[0])), MAX_STEP)
                w, tw = self._assemble(s, tt)
                self.info.setdefault("candidates", []).append(
                    w
                )  # every optimised trajectory, verified or not (experiments score them)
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
        from scipy.spatial import cKDTree

        states, _ = densify(path, MAX_STEP)
        sph = self.field.robot.spheres_3d(torch.as_tensor(states, dtype=torch.float64)).reshape(-1, 4).numpy()
        dim = self.field.robot.workspace_dim
        tree = cKDTree(self.cloud)
        hits = tree.query_ball_point(sph[:, :dim], sph[:, 3] + NEAR_PATH)
        idx = (
            np.unique(np.concatenate([np.asarray(h, dtype=np.int64) for h in hits]))
            if len(hits)
            else np.zeros(0, np.int64)
        )
        self.info["optimiser_points"] = int(len(idx))
        return self.cloud[idx]

    def _ompl(self, q_s: np.ndarray, q_g: np.ndarray):
        name = self.method[5:]
        validity = ExactValidity(self.checker, self.scene, self.cloud if self.scene is None else None)
        path, info = ompl_planners.solve(name, validity, q_s, q_g, self.time_limit, seed=self.seed, simplify=True)
        self.info["sampling"] = info | {"exact_states": validity.calls}
        if path is None:
            raise _Failure(f"{name} found no path in {self.time_limit} s ({info['status']})")
        w, tw = retime.sample_polyline(path, self.limits.velocity, self.limits.acceleration, MAX_STEP)
        check = self._verify(w)
        if not check.ok:
            raise _Failure(f"{name}'s path failed verification ({check.reason})")
        return w, tw, self.info


def _replace(config: OptimizerConfig, **kw) -> OptimizerConfig:
    return OptimizerConfig.from_dict(config.as_dict() | kw)
