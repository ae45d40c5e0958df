"""``cssdf.ik``: a tool pose in, joint configurations that reach it and keep clear of obstacles out.

How (docs/planning.md, "Pose goals"):
1. Kinematics: Levenberg-Marquardt on the frame's pose error from many seeds (planning/ik/_kernels.py, compiled;
   ``near`` first when given, then uniform draws inside the joint limits from ``seed``), in chunks of
   ``CHUNK`` seeds, stopping once enough solutions are kept.
2. Clearance: each converged state's field distance ``d`` (eq. 4: obstacles, self-collision and joint
   limits) truncated a little above ``margin`` (``margin=0``: no field at all, the sphere model decides --
   free on it is ``d >= 0`` -- and ``clearance`` is NaN). Below the margin the state is pushed along the pose's
   null space ``N = I - J^+ J`` by the field's gradient (a Newton step on ``d`` that leaves the pose as it
   is, to first order), then put back on the pose by the same solver, up to ``PUSHES`` times. A 7-joint
   arm at a full pose has a one-dimensional null space (the elbow's circle): where the tool's own spheres
   sit within the margin of an obstacle no push helps, and the state is kept as a solution below the
   margin (``meets_margin`` False) if the exact checker calls it free.
3. Verification: free on the conservative sphere model at 0 m is free for the meshes (no exact check
   needed); otherwise the exact checker decides (the scene's primitives when given, else the cloud).
Solutions closer than ``DISTINCT`` rad (largest joint difference) to one already kept are dropped, so
``max_solutions > 1`` gives distinct ones.
"""

from __future__ import annotations

import math
import time
import weakref

import numpy as np

from ..._arrays import check_count, check_number, joint_vector
from ...errors import InvalidInputError
from ...field.distance_field import DistanceField
from ..obstacles import cloud_proximity, exact_checker, planning_cell
from ..sphere_checks import SphereChecks
from ..validity import ExactValidity
from ...robots.frames import resolve_frame
from ...robots.kinematic_arrays import KinematicArrays
from ...scenes.scene import Scene
from . import _kernels
from .result import IKResult
from .target import Target, as_target

CHUNK = 8  # seeds a kernel call
MAX_ITER = 100
PUSHES = 4
PUSH_PROGRESS = 1e-3  # rad: a push that gains less ends the pushing
PUSH_OVER = 0.01  # rad: a push aims this far above the margin
PUSH_STEP = 0.3  # rad: the largest push
TRUNCATE_OVER = 0.05  # rad: the field is asked exactly to margin + this
DISTINCT = 0.1  # rad
BELOW_MARGIN_EXTRA = 1
DEFAULT_MARGIN = 0.01  # rad: the planner's (planning/planner.py); 0 would accept states on a joint limit
ROTATION_WEIGHT = 0.2  # m/rad: a radian of orientation error weighs as 0.2 m of position error
_KIN: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()  # robot -> its float64 pack, while it lives


def _kinematics(robot) -> KinematicArrays:
    if robot not in _KIN:
        _KIN[robot] = KinematicArrays.from_robot(robot, np.float64)
    return _KIN[robot]


def _check(field, scene, seeds, margin, position_tol, orientation_tol, max_solutions, seed, time_limit) -> None:
    if not isinstance(field, DistanceField):
        raise InvalidInputError(f"field must be a cssdf DistanceField (cssdf.load_field), got {type(field).__name__}")
    if scene is not None and not isinstance(scene, Scene):
        raise InvalidInputError(f"scene must be a cssdf.Scene or None, got {type(scene).__name__}")
    if scene is not None and scene.dim != field.robot.workspace_dim:
        raise InvalidInputError(f"scene is {scene.dim}-D, the robot's workspace {field.robot.workspace_dim}-D")
    check_count("seeds", seeds, 1)
    check_count("max_solutions", max_solutions, 1)
    check_number("margin", margin, False, "rad")
    check_number("position_tol", position_tol, True, "m")
    check_number("orientation_tol", orientation_tol, True, "rad")
    check_number("time_limit", time_limit, True, "s")
    if seed is not None:
        check_count("seed", seed, 0)


class _Search:
    """One call's state: the target, the frame, the obstacles and the judges."""

    def __init__(self, field, target: Target, frame, points, scene, margin, tols) -> None:
        robot = field.robot
        self.field, self.robot, self.target, self.margin = field, robot, target, float(margin)
        self.frame = resolve_frame(robot, frame)
        self.kin = _kinematics(robot)
        self.lower = robot.lower.double().numpy()
        self.upper = robot.upper.double().numpy()
        self.pos_tol, self.rot_tol = tols
        self.rot_weight = ROTATION_WEIGHT if target.rotation is not None else 0.0
        self.Rg = target.rotation if target.rotation is not None else np.eye(3)
        proximity = cloud_proximity(points, robot.workspace_dim, planning_cell(robot))
        self.cloud = np.ascontiguousarray(proximity.points[:, : robot.workspace_dim], dtype=np.float32)
        checker = exact_checker(robot)
        self.spheres = SphereChecks(robot, proximity, scene, fixed_links=checker.fixed_links)
        self.lip = float(self.spheres.model.lip.max())  # m a sphere moves per rad, at most
        self.exact = ExactValidity(
            checker, scene, None if scene is not None else proximity.points[:, : robot.workspace_dim]
        )
        self.counts = {"seeds": 0, "converged": 0, "pushed": 0, "exact_checks": 0}

    def solve(self, seeds: np.ndarray, want: int, max_iter: int = MAX_ITER):
        """``seeds (M, dof)`` -> (q, errors (M, 2), steps (M,)) for the seeds run (``want``: stop after)."""
        M, J = seeds.shape
        q, err, its = np.empty((M, J)), np.empty((M, 2)), np.empty(M, np.int64)
        n = _kernels.solve_seeds(
            np.ascontiguousarray(seeds, np.float64), self.kin, self.frame.body, self.frame.placement, self.Rg,
            self.target.position, self.rot_weight, self.lower, self.upper, max_iter, self.pos_tol, self.rot_tol,
            want, q, err, its,
        )  # fmt: skip
        return q[:n], err[:n], its[:n]

    def within(self, err: np.ndarray) -> np.ndarray:
        return (err[:, 0] <= self.pos_tol) & (err[:, 1] <= self.rot_tol)

    def clearance(self, q: np.ndarray):
        """``q (dof,)`` -> (field distance, its gradient (dof,)), exact to ``margin + TRUNCATE_OVER``; the
        network asked for the cloud only where the sphere model cannot place every point that far."""
        cap = self.margin + TRUNCATE_OVER
        near = len(self.cloud) and self.spheres.distance_bounds(q[None], cap * self.lip)[0] < cap
        r = self.field.query(q.astype(np.float32), self.cloud if near else None, grad=True, max_distance=cap)
        return float(r.distance), np.asarray(r.gradient, np.float64)

    def push(self, q: np.ndarray, d: float, g: np.ndarray):
        """Moves ``q`` along the pose's null space towards ``d >= margin`` (module doc) -> (q, d, err)."""
        err = None
        for _ in range(PUSHES):
            Jac, pose = np.empty((6, self.robot.dof)), np.empty((4, 4))
            _kernels.frame_jacobian(q, self.kin, self.frame.body, self.frame.placement, self.rot_weight, Jac, pose)
            rows = Jac if self.rot_weight > 0 else Jac[:3]
            v = g - np.linalg.pinv(rows) @ (rows @ g)  # the gradient's part in the null space
            gv = float(g @ v)
            if gv <= 1e-9:
                break
            dq = v * ((self.margin + PUSH_OVER - d) / gv)
            dq *= min(1.0, PUSH_STEP / max(float(np.abs(dq).max()), 1e-12))
            moved, e, _ = self.solve(np.clip(q + dq, self.lower, self.upper)[None], 1, max_iter=30)
            if not self.within(e)[0]:
                break
            d_new, g_new = self.clearance(moved[0])
            if d_new < d + PUSH_PROGRESS:
                break  # the pose holds the spheres that decide (the tool's own): no push lifts them
            q, err, d, g = moved[0], e[0], d_new, g_new
            if d >= self.margin:
                self.counts["pushed"] += 1
                break
        return q, d, err

    def free(self, q: np.ndarray) -> bool:
        if self.spheres.states(q[None], 0.0)[0]:
            return True  # the sphere model is conservative: free on it is free for the meshes
        self.counts["exact_checks"] += 1
        return bool(self.exact.states(q[None])[0])


def _enough(kept: list, max_solutions: int) -> bool:
    """Enough solutions at the margin, or ``BELOW_MARGIN_EXTRA`` more free ones than asked whatever their
    margin (a pose whose tool sits within the margin of an obstacle: more seeds would not lift it)."""
    return sum(k[3] for k in kept) >= max_solutions or len(kept) >= max_solutions + BELOW_MARGIN_EXTRA


def ik(
    field,
    target,
    points=None,
    *,
    frame: str | None = None,
    scene: Scene | None = None,
    seeds: int = 64,
    margin: float = DEFAULT_MARGIN,
    position_tol: float = 1e-3,
    orientation_tol: float = 1e-2,
    max_solutions: int = 1,
    near=None,
    seed: int | None = None,
    time_limit: float = 1.0,
) -> IKResult:
    """Joint configurations ``(M, dof)`` that put ``frame`` (None: the robot's tool frame, ``Robot.
    tool_frame``; any name of ``Robot.frames``, listed by ``cssdf info``) at ``target`` (``planning/ik/target.py``: a
    ``cssdf.Pose``, a 4x4 matrix, ``x y z qx qy qz qw`` or a position; base frame) to ``position_tol`` (m)
    and ``orientation_tol`` (rad), inside the joint limits, free among ``points (N, dim)`` (or ``scene``'s
    primitives, which then judge) by the exact checker, the field's distance kept ``>= margin`` (rad)
    where the pose allows (module doc). ``seeds``: how many starts at most (``near (dof,)`` the first, the
    rest uniform from ``seed``; None: 0); ``time_limit`` (s) ends the search early. A pose no seed
    reaches, or reaches only in collision, is ``success=False`` with the reason in ``info``. The time limit is
    looked at between chunks of ``CHUNK`` seeds (a chunk's clearance and checks run to their end).
    Solutions: at the margin first, then nearest to ``near``, else largest clearance first (at
    ``margin=0``, where no clearance is asked, in the order found)."""
    t0 = time.perf_counter()
    _check(field, scene, seeds, margin, position_tol, orientation_tol, max_solutions, seed, time_limit)
    robot = field.robot
    goal = as_target(target, robot.workspace_dim)
    search = _Search(field, goal, frame, points, scene, margin, (float(position_tol), float(orientation_tol)))
    t_search = time.perf_counter()  # the time limit is the search's: the judges' one-time set-up is not in it
    rng = np.random.default_rng(0 if seed is None else int(seed))
    starts = search.lower + rng.random((int(seeds), robot.dof)) * (search.upper - search.lower)
    if near is not None:
        starts[0] = np.clip(joint_vector(near, robot.dof, "near"), search.lower, search.upper)
    kept: list[tuple] = []  # (q, err, d, meets)
    best_err = np.array([math.inf, math.inf])
    collided = 0
    done = 0
    while done < len(starts) and not _enough(kept, max_solutions):
        if time.perf_counter() - t_search > time_limit:
            break
        chunk = starts[done : done + CHUNK]
        q, err, _ = search.solve(chunk, max_solutions - sum(k[3] for k in kept))
        done += len(q)
        search.counts["seeds"] = done
        ok = search.within(err)
        if not ok.all():
            worst = err[~ok]
            i = int(np.argmin(worst[:, 0] + ROTATION_WEIGHT * worst[:, 1]))
            if worst[i, 0] + ROTATION_WEIGHT * worst[i, 1] < best_err[0] + ROTATION_WEIGHT * best_err[1]:
                best_err = worst[i]
        for qi, ei in zip(q[ok], err[ok]):
            search.counts["converged"] += 1
            if any(np.abs(qi - k[0]).max() < DISTINCT for k in kept):
                continue
            if search.margin == 0:  # the sphere model decides: free on it is a field distance >= 0
                if not search.free(qi):
                    collided += 1
                    continue
                kept.append((qi, ei, math.nan, bool(search.spheres.states(qi[None], 0.0)[0])))
                continue
            d, g = search.clearance(qi)
            if d < search.margin:
                qi2, d2, e2 = search.push(qi, d, g)
                if e2 is not None:
                    qi, d, ei = qi2, d2, e2
            if not search.free(qi):
                collided += 1
                continue
            kept.append((qi, ei, d, d >= search.margin))
    info = dict(search.counts, seconds=time.perf_counter() - t0, frame=search.frame.name)
    if not kept:
        if search.counts["converged"] == 0 and done < len(starts):
            info["failure"] = "time limit"
            info["reason"] = f"no solution in the time limit ({time_limit} s, {done} of {len(starts)} seeds tried)"
        elif search.counts["converged"] == 0:
            info["failure"] = "unreachable"
            info["reason"] = (
                f"unreachable at tolerance ({position_tol} m, {orientation_tol} rad) from {done} seeds: the "
                f"closest reached {best_err[0]:.4g} m, {best_err[1]:.4g} rad"
            )
        else:
            info["failure"] = "collision"
            info["reason"] = (
                f"no collision-free solution in {done} seeds: {search.counts['converged']} reached the pose, "
                f"{collided} of the distinct ones in collision by the exact checker"
            )
    ref = None if near is None else joint_vector(near, robot.dof, "near")
    # at margin 0 the clearance is not asked (NaN): by distance to near, else in the order found
    kept.sort(key=lambda k: (not k[3], float(np.abs(k[0] - ref).sum()) if ref is not None else -np.nan_to_num(k[2])))
    kept = kept[:max_solutions]
    J = robot.dof
    return IKResult(
        success=bool(kept),
        solutions=np.array([k[0] for k in kept]).reshape(-1, J),
        position_error=np.array([k[1][0] for k in kept]),
        orientation_error=np.array([k[1][1] for k in kept]),
        clearance=np.array([k[2] for k in kept]),
        meets_margin=np.array([bool(k[3]) for k in kept], dtype=bool),
        info=info,
    )
