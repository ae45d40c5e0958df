"""A peer controller for the safe-MPC experiment: roboplan 0.7.0's Oink one-step QP (``roboplan.optimal_ik``).

``python -m cssdf.experiments.oink_peer --runs N --out FILE.jsonl`` runs it on the experiment's Panda runs
(experiments/mpc.py: the same ``make_runs`` draw, sensor, cell and exact checker inside ``run_episode``),
writes one JSON line per run and prints the summary. roboplan is not a cssdf dependency
(``pip install roboplan==0.7.0``); without it ``OinkPeer`` raises ``MissingDependencyError``.

Oink (roboplan's "optimal IK") solves one QP per control step in the displacement ``dq = u dt`` with
ProxQP: a weighted sum of task costs, subject to constraints and to control barrier functions
``J_h dq / dt + gamma h / (1 + |h|) >= 0``. ``OinkPeer`` uses, per step (roboplan names):

- task ``ConfigurationTask`` toward ``goal`` (joint space), joint weights all ``task_weight`` = 10
  (``TASK_WEIGHT``; Oink has no default for them), Oink's defaults otherwise (``task_gain`` 1: the whole
  remaining displacement asked for in one step; ``lm_damping`` 0, ``priority`` 1). Why 10: the barrier's
  safe-displacement regularisation (``safe_displacement_gain / (2 |J_h|^2) |dq|^2``, Oink's default gain 1)
  weighs ~80 where the closest pairs' Jacobians are ~0.1 m/rad, against the task's ``w^2``; with weights 1
  the peer crawled in free space (run 0 of seed 0, the cell alone: 1.07 rad/s top joint speed over its
  first 50 steps, not at the goal after 5 s), with 10 it moves at its velocity limits (2.61 rad/s, the
  same as with 100), as SafeMPC and the nominal motion the runs are timed against do;
- constraints ``VelocityLimit`` at cssdf's ``motion_limits(robot).velocity`` (the URDF's, as SafeMPC's
  ``u_max``), ``dt`` = 0.01 s, and ``PositionLimit`` (the URDF's joint limits, Oink's gain 1; SafeMPC holds
  its predicted states to the same limits). No ``AccelerationLimit``: SafeMPC has none either;
- barrier ``SelfCollisionBarrier``: despite its name it constrains the closest ``n_collision_pairs`` of
  ALL the scene's active collision pairs (coal distances between the robot's collision meshes, and
  between them and every obstacle geometry), ``h = d - d_min``. ``d_min`` = 0.05 m (``D_MIN``): SafeMPC's
  margin is ``gamma`` = 0.05 in the field's units (rad), the closest workspace analogue is 5 cm, and 5 cm
  also covers the gap between roboplan's meshes and the convex hulls (containing them) the exact checker judges.
  ``n_collision_pairs`` = 10 (``N_PAIRS``; Oink's default is 1, which with a table, shelf objects and the
  box gives a row to whichever single pair is closest and none to the box while the table is nearer):
  about SafeMPC's row count (the self term plus, per cloud, its closest point and 3 further minima).
  Oink's defaults otherwise: barrier ``gain`` 1, ``safe_displacement_gain`` 1, ``safety_margin`` 0,
  ``d_max`` 0.25 m (broadphase culling; a step moves a link < 3 cm), ``OinkSettings()`` (eps_abs 1e-6,
  max_iter 10000, warm start on, ``primal_infeasibility_solving`` on: an infeasible QP is answered by its
  least-squares relaxation), Tikhonov ``regularization`` 1e-12;
- after the QP, Oink's own post-solve check ``enforceBarriers`` (its documented control-loop pattern; on by
  default, ``enforce_barriers``): a joint whose step would leave a barrier violated, and not less violated,
  is zeroed.

The answer is ``dq / dt``, clipped into the velocity box: an infeasible QP's least-squares answer can ask
up to ~1.5x the limits (seen when the arm starts within ``d_min`` of the box); ``last_info.clipped``
counts those steps. A QP that fails outright (roboplan raises ``RuntimeError``), or a non-finite answer,
gives zero velocity and adds one to ``last_info.fallbacks``.

How the peer sees the world (``points`` is ``[static_points, seen]`` in the experiment, or one array):

- the static cell as roboplan's own primitives, exactly, from the cssdf ``Scene`` (experiments/mpc.py
  ``setting("panda").static``, ``table_pick``), through ``RoboplanPeer.panda`` (experiments/roboplan_peer.py:
  example-robot-data's URDF + SRDF, fingers locked at 0.04 m, the mount link and obstacle-obstacle pairs
  disabled), so the cell's map cloud is not used (``static_points`` only tells its rows apart in one
  array). SafeMPC reads the same cell from its 3 cm cloud; primitives are the cell's geometry itself;
- the moving box as the camera sees it, rebuilt every step from ``seen`` (the camera's points with the
  shadow fill, the same cloud SafeMPC gets): ONE roboplan ``Box``, the bounding box of the seen points'
  occupied 2 cm voxels (``voxel``, octomap's grid ``[k r, (k + 1) r)``: what an octree of the points at
  2 cm would hold, closed to its bounding box). The obstacle is an axis-aligned box, so its box fits
  what is seen; the fill makes it reach up to 10 cm beyond the true box on the hidden sides, as SafeMPC's
  cloud does. While the quantised size stays the same the box is moved (``updateGeometryPlacement``, 17 us,
  nothing rebuilt); when it changes (or the box appears or leaves) the geometry is removed and added again
  with its pairs set (the cell's obstacles and the mount link disabled), and Oink, task, limits and barrier
  are rebuilt: roboplan's Python API has no ``Oink.refreshContext``, and an Oink whose scene gained or
  lost geometry refuses to solve (its context is a snapshot; "Rebuild the context (and any solver holding
  one)"). A rebuild costs ~2.5 ms (remove 0.6, add 0.6, pairs 0.5, Oink 0.7) and drops ProxQP's warm start.
- Why not an octree of the seen points, replaced every step (what ``RoboplanPeer`` does for a cloud): the
  same replace-and-rebuild each step, and coal's mesh-octree distances make the barrier itself slow. With
  the camera's ~1850 points of a run (~1250 occupied 2 cm voxels) near the arm, one ``solveIk`` took
  20-50 ms at 2 cm and 10-15 ms at 4 cm, against 0.7-1.5 ms with the fitted box (table_pick scene, this
  machine, 2 shared cores). 100 Hz asks for < 10 ms.

Oink is one-step and sees the box where it is now: no prediction, no closing speed (SafeMPC's
``anticipation``), and its barrier is the static CBF of the current distance. ``run_oink_rows`` draws the
experiment's Panda runs with ``make_runs`` and gives each the sensor noise it gets in the experiment's
H = 1 row (``sensor_generator(st, [], seed, 1)`` through the runs in order: Oink is a one-step controller).

Measured (``--runs 100``, seed 0, this machine's 2 shared cores; the draw depends on SafeMPC, which
``make_runs`` times the box against, as it stood that day): step 2.63 ms mean, 7.2 ms p99 (43 ms max);
14 / 100 runs with a collision (1.77 % of steps), 86 goals reached (median 2.76 s), no fallback, 26 steps
clipped, 1631 steps ``enforced``, 12917 rebuilds (~26 % of steps). With ``--task-weight 1`` on the same
draw: 14 colliding runs (1.57 % of steps), 42 goals reached, 2.96 ms mean step.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from .._arrays import check_count, check_number, joint_vector, real_array
from ..errors import (
    InvalidInputError,
    MissingDependencyError,
    NonFiniteInputError,
    PointDimensionError,
    RobotModelError,
    ShapeError,
)
from ..field.pretrained import load_field
from ..geometry.checker import ExactChecker
from ..robots.motion import motion_limits
from ..robots.registry import load_robot
from ..scenes.scene import Scene
from .mpc import episode, make_runs, sensor_generator, setting
from .roboplan_peer import RoboplanOptions, RoboplanPeer

DT = 0.01  # s: the experiment's control period (experiments/mpc.py DT)
D_MIN = 0.05  # m: the barrier's minimum distance (module doc)
N_PAIRS = 10  # closest collision pairs given a barrier row (module doc; Oink's default is 1)
VOXEL = 0.02  # m: the grid the seen box is quantised to (module doc)
TASK_WEIGHT = 10.0  # the configuration task's joint weights (module doc)
STATIC_TOL = 0.01  # m: in one array, points within this of the static cell are the cell's (module doc)
BOX_NAME = "seen_box"
_BOX_COLOR = np.array([0.9, 0.3, 0.1, 1.0])
_LIMIT_SLACK = 1e-3  # relative: an answer beyond the velocity box by more than this counts as clipped


def _optimal_ik():
    try:
        import roboplan.core as core
        import roboplan.optimal_ik as oik
    except ImportError as exc:
        raise MissingDependencyError("the Oink peer needs the roboplan package: pip install 'roboplan==0.7.0'") from exc
    return core, oik


@dataclass
class OinkInfo:
    """What the last ``step`` did. ``status``: ``"solved"``, ``"solved (clipped)"`` (the QP's answer was
    beyond the velocity box: an infeasible QP's least-squares relaxation), ``"enforced"`` (Oink's
    ``enforceBarriers`` zeroed joints), or ``"fallback (<roboplan's message>)"`` (zero velocity).
    ``solve_s``: Oink's ``solveIk`` + ``enforceBarriers``; ``box_s``: the seen box's update (move, or
    remove + add + rebuild); ``rebuilt``: whether this step rebuilt the solver; ``seen``: the camera's
    point count; ``box``: the seen box's ``(lower, upper)`` corners (m) or None. Counts since ``reset``:
    ``fallbacks``, ``clipped``, ``enforced``, ``rebuilds``, ``steps``. ``active`` and ``index``: SafeMPC's
    fields (run_episode's ``keep_trajectory`` reads them); Oink's Python API does not expose its barrier
    values, so they stay empty / -1."""

    status: str = ""
    solve_s: float = 0.0
    box_s: float = 0.0
    rebuilt: bool = False
    seen: int = 0
    box: tuple | None = None
    fallbacks: int = 0
    clipped: int = 0
    enforced: int = 0
    rebuilds: int = 0
    steps: int = 0
    active: list = field(default_factory=list)
    index: int = -1


class OinkPeer:
    """roboplan's Oink as a controller for ``run_episode`` (control/simulate.py): ``reset()``, then
    ``step(q, goal, points) -> u (dof,)`` rad/s per control period (module doc).

    ``static``: the cell (a 3-D cssdf ``Scene``, its obstacles as roboplan primitives; None: empty);
    ``static_points``: the cell's map cloud as the simulator passes it, used only to tell its rows apart
    when ``points`` comes as one array. ``robot``: the cssdf Panda (loaded when None) for the velocity
    limits. Bad input raises the typed errors of ``cssdf.errors``; the solver itself never raises.
    """

    def __init__(
        self,
        static: Scene | None = None,
        static_points: np.ndarray | None = None,
        *,
        robot=None,
        dt: float = DT,
        d_min: float = D_MIN,
        n_collision_pairs: int = N_PAIRS,
        voxel: float = VOXEL,
        enforce_barriers: bool = True,
        static_tol: float = STATIC_TOL,
        task_weight: float = TASK_WEIGHT,
    ) -> None:
        core, oik = _optimal_ik()
        self._core, self._oik = core, oik
        check_number("dt", dt, True, "s")
        check_number("d_min", d_min, False, "m")
        check_count("n_collision_pairs", n_collision_pairs, 1)
        check_number("voxel", voxel, True, "m")
        check_number("static_tol", static_tol, False, "m")
        check_number("task_weight", task_weight, True, "1/rad")
        self.task_weight = float(task_weight)
        if not isinstance(enforce_barriers, bool):
            raise InvalidInputError(f"enforce_barriers must be a bool, got {enforce_barriers!r}")
        if static is None:
            static = Scene((), 3)
        if not isinstance(static, Scene) or static.dim != 3:
            raise InvalidInputError("static must be a 3-D cssdf Scene (or None)")
        self.dt, self.d_min, self.n_collision_pairs = float(dt), float(d_min), int(n_collision_pairs)
        self.voxel, self.enforce_barriers, self.static_tol = float(voxel), enforce_barriers, float(static_tol)
        self.static = static
        self._static_points = None if static_points is None else self._cloud(static_points, "static_points")
        if robot is None:
            robot = load_robot("panda")
        # the scene: URDF + SRDF, fingers locked, the cell's primitives, their pairs (RoboplanPeer)
        self._peer = RoboplanPeer.panda(static, RoboplanOptions(toppra=False, shortcut=False))
        scene = self.scene = self._peer.scene
        self.group = self._peer.options.group
        names = list(self._peer.joint_names)  # the caller's order (cssdf's Panda)
        group = list(scene.getJointGroupInfo(self.group).joint_names)  # Oink's variable order
        if sorted(group) != sorted(names):
            raise RobotModelError(f"group '{self.group}' drives {group}, the caller's joints are {names}")
        self.dof = len(names)
        if robot.dof != self.dof:
            raise RobotModelError(f"robot has {robot.dof} joints, roboplan's group '{self.group}' {self.dof}")
        self._perm = np.array([names.index(n) for n in group])  # caller -> group: u_group = u[perm]
        self.u_max = np.asarray(motion_limits(robot).velocity, dtype=np.float64).copy()
        self._q_full = np.asarray(scene.getCurrentJointPositions(), dtype=np.float64).copy()  # fingers locked
        self._T_world_base = np.asarray(scene.forwardKinematics(self._q_full, self._peer.options.base_link))
        self._off_pairs = [(BOX_NAME, n) for n in self._peer.obstacle_names] + [
            (BOX_NAME, m) for m in self._peer.options.mount_links
        ]
        self.reset()

    # ------------------------------------------------------------------ solver
    def _build(self) -> None:
        """Oink, its task, limits and barrier on the scene as it stands (module doc: after any geometry
        change roboplan asks for a new solver)."""
        oik = self._oik
        self._oink = oink = oik.Oink(self.scene, self.group, oik.OinkSettings())
        self._q_idx = np.asarray(oink.q_indices, dtype=np.int64)
        self._v_idx = np.asarray(oink.v_indices, dtype=np.int64)
        self._task = oik.ConfigurationTask(oink, self._q_full[self._q_idx].copy(), np.full(self.dof, self.task_weight))
        self._constraints = [oik.VelocityLimit(oink, self.dt, self.u_max[self._perm].copy()), oik.PositionLimit(oink)]
        self._barriers = [
            oik.SelfCollisionBarrier(
                oink,
                self.scene,
                self.dt,
                oik.SelfCollisionBarrierOptions(n_collision_pairs=self.n_collision_pairs, d_min=self.d_min),
            )
        ]

    def reset(self) -> None:
        """Forget the episode: the seen box leaves the scene, the solver is built afresh (ProxQP's warm
        start included, so a run's answers depend on its own inputs only), the counts restart."""
        if getattr(self, "_box_keys", None) is not None:
            self.scene.removeGeometry(BOX_NAME)
        self._box_keys: tuple | None = None  # (lo, hi) integer voxel extents of the box in the scene
        self._build()
        self.last_info = OinkInfo()

    # ------------------------------------------------------------------ input
    def _cloud(self, p, name: str) -> np.ndarray:
        a = real_array(p, name, "an (N, 3) array of points (m)", keep_float32=True)
        if a.ndim != 2:
            raise ShapeError(f"{name} must have shape (N, 3), got {a.shape}")
        if a.shape[1] != 3:
            raise PointDimensionError(f"{name} are {a.shape[1]}-D, the Panda's workspace is 3-D")
        if not np.all(np.isfinite(a)):
            raise NonFiniteInputError(f"{name} holds NaN or inf")
        return a

    def _seen(self, points) -> np.ndarray:
        """The moving obstacle's points: ``[static_points, seen, ...]`` -> the clouds after the first; one
        array -> the rows after the static cloud where it begins with it, else the points farther than
        ``static_tol`` from the cell (``Scene.sdf``, ~13 ms for the experiment's cloud)."""
        if points is None:
            return np.zeros((0, 3))
        if isinstance(points, (list, tuple)):
            clouds = [self._cloud(p, f"points[{i}]") for i, p in enumerate(points)]
            if not clouds:
                raise InvalidInputError("points is an empty list: give [static_points, seen]")
            rest = clouds[1:]
            return np.concatenate(rest).astype(np.float64) if rest else np.zeros((0, 3))
        a = self._cloud(points, "points")
        s = self._static_points
        if s is not None and len(a) >= len(s) and np.array_equal(a[: len(s)], s):
            return a[len(s) :].astype(np.float64)
        if not len(self.static) or not len(a):
            return a.astype(np.float64)
        return a[self.static.sdf(a) > self.static_tol].astype(np.float64)

    # ------------------------------------------------------------------ the seen box
    def _update_box(self, seen: np.ndarray) -> bool:
        """Put the seen box where ``seen`` says (module doc); whether the solver was rebuilt."""
        scene = self.scene
        if len(seen) == 0:
            if self._box_keys is None:
                return False
            scene.removeGeometry(BOX_NAME)
            self._box_keys = None
            self._build()
            return True
        keys = np.floor(seen / self.voxel).astype(np.int64)
        lo_k, hi_k = keys.min(0), keys.max(0) + 1
        lo, hi = lo_k * self.voxel, hi_k * self.voxel
        T = np.eye(4)
        T[:3, 3] = (lo + hi) / 2
        T = self._T_world_base @ T
        self.last_info.box = (lo, hi)
        if self._box_keys is not None and np.array_equal(self._box_keys[1] - self._box_keys[0], hi_k - lo_k):
            scene.updateGeometryPlacement(BOX_NAME, "universe", T)  # same size: moved, nothing rebuilt
            self._box_keys = (lo_k, hi_k)
            return False
        if self._box_keys is not None:
            scene.removeGeometry(BOX_NAME)
        size = hi - lo
        scene.addBoxGeometry(BOX_NAME, "universe", self._core.Box(*(float(v) for v in size)), T, _BOX_COLOR)
        scene.setCollisions(self._off_pairs, False)
        self._box_keys = (lo_k, hi_k)
        self._build()
        return True

    # ------------------------------------------------------------------ step
    def step(self, q, goal, points=None) -> np.ndarray:
        """``u (dof,)`` rad/s toward ``goal`` for the next ``dt`` (module doc), within ``[-u_max, u_max]``."""
        q = joint_vector(q, self.dof, "q")
        goal = joint_vector(goal, self.dof, "goal")
        seen = self._seen(points)
        info = self.last_info
        info.box = None
        t0 = time.perf_counter()
        info.rebuilt = self._update_box(seen)
        info.rebuilds += int(info.rebuilt)
        info.box_s = time.perf_counter() - t0
        info.seen = len(seen)

        full = self._q_full.copy()
        full[self._q_idx] = q[self._perm]
        self._task.setTargetConfiguration(np.ascontiguousarray(goal[self._perm]))
        dq = np.zeros(self._oink.num_variables)
        status = "solved"
        t1 = time.perf_counter()
        try:
            self._oink.solveIk(full, [self._task], self._constraints, self._barriers, dq)
            if self.enforce_barriers:
                dq_full = np.asarray(self.scene.toFullJointVelocities(self.group, dq), dtype=np.float64).copy()
                before = dq_full[self._v_idx].copy()
                self._oink.enforceBarriers(full, self._barriers, dq_full)
                dq = dq_full[self._v_idx]
                if not np.array_equal(before, dq):
                    status = "enforced"
            if not np.all(np.isfinite(dq)):
                raise RuntimeError("non-finite answer")
        except RuntimeError as exc:
            info.solve_s = time.perf_counter() - t1
            info.fallbacks += 1
            info.steps += 1
            info.status = f"fallback ({str(exc).splitlines()[0] if str(exc) else type(exc).__name__})"
            return np.zeros(self.dof)
        info.solve_s = time.perf_counter() - t1
        u = np.empty(self.dof)
        u[self._perm] = dq / self.dt
        if np.any(np.abs(u) > self.u_max * (1 + _LIMIT_SLACK)):
            info.clipped += 1
            status = "solved (clipped)" if status == "solved" else f"{status} (clipped)"
        info.enforced += int(status.startswith("enforced"))
        info.steps += 1
        info.status = status
        return np.clip(u, -self.u_max, self.u_max)


# ---------------------------------------------------------------------- the experiment's runs
def _summary(rows: list[dict]) -> dict:
    ms = np.concatenate([r["step_ms"] for r in rows]) if rows else np.zeros(0)
    steps = sum(r["steps"] for r in rows)
    return {
        "runs": len(rows),
        "step_ms_mean": float(ms.mean()) if len(ms) else float("nan"),
        "step_ms_p99": float(np.percentile(ms, 99)) if len(ms) else float("nan"),
        "colliding_runs": sum(r["collided"] for r in rows),
        "collision_rate_pct": 100.0 * sum(r["collided_steps"] for r in rows) / max(steps, 1),
        "goal_reached": sum(r["reached"] for r in rows),
        "fallbacks": sum(r["fallbacks"] for r in rows),
        "clipped_steps": sum(r["clipped"] for r in rows),
        "enforced_steps": sum(r["enforced"] for r in rows),
        "rebuilds": sum(r["rebuilds"] for r in rows),
        "mci_max": max((r["mci"] for r in rows), default=float("nan")),
    }


def run_oink_rows(runs: int, seed: int = 0, progress: bool = True, **peer_keywords) -> dict:
    """The experiment's Panda draw (``make_runs(field, checker, setting("panda"), runs, seed)``), each run
    by ``OinkPeer`` (``peer_keywords``) through ``episode`` (``run_episode``, the exact checker), with the
    H = 1 row's sensor generator (module doc). Returns ``{"runs": [...], "summary": {...}}``: per run
    ``run``, ``collided`` (any colliding step), ``collided_steps``, ``reached`` (goal within 0.02 rad after
    the box left), ``reached_at`` (s), ``steps``, ``mci`` (largest joint speed, rad/s), ``fallbacks``,
    ``clipped``, ``enforced``, ``rebuilds`` and ``step_ms`` (each ``step``'s time, ms, as run_episode
    timed it); the summary: mean / p99 step ms over every step, colliding runs, the share of steps in
    collision (%), goals reached, and the counts summed."""
    check_count("runs", runs, 1)
    field_ = load_field("panda")
    field_.warmup()
    checker = ExactChecker(field_.robot)
    st = setting("panda")
    drawn = make_runs(field_, checker, st, runs, seed)
    peer = OinkPeer(st.static, st.static_points, robot=field_.robot, **peer_keywords)
    rng = sensor_generator(st, [], seed, 1)
    rows = []
    for i, r in enumerate(tqdm(drawn, desc="oink panda", unit="run", disable=not progress)):
        ep = episode(peer, checker, st, r, rng)
        info = peer.last_info
        rows.append(
            {
                "run": i,
                "collided": bool(ep.any_collision),
                "collided_steps": int(ep.collided_steps),
                "reached": ep.reached_at is not None,
                "reached_at": ep.reached_at,
                "steps": int(ep.steps),
                "mci": float(ep.max_speed),
                "fallbacks": int(ep.fallbacks),
                "clipped": int(info.clipped),
                "enforced": int(info.enforced),
                "rebuilds": int(info.rebuilds),
                "step_ms": [1e3 * s for s in ep.loop_s],
            }
        )
    settings = {
        "task_weight": peer.task_weight,
        "n_collision_pairs": peer.n_collision_pairs,
        "d_min": peer.d_min,
        "enforce_barriers": peer.enforce_barriers,
        "voxel": peer.voxel,
    }
    return {"runs": rows, "summary": {"seed": seed, **settings, **_summary(rows)}}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(prog="python -m cssdf.experiments.oink_peer", description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=100, help="runs of the experiment's Panda draw")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", required=True, help="JSONL file: one line per run")
    ap.add_argument("--task-weight", type=float, default=TASK_WEIGHT, help="the configuration task's joint weights")
    ap.add_argument("--pairs", type=int, default=N_PAIRS, help="closest collision pairs with a barrier row")
    ap.add_argument("--d-min", type=float, default=D_MIN, help="the barrier's minimum distance (m)")
    ap.add_argument("--no-enforce-barriers", action="store_true", help="skip Oink's post-solve enforceBarriers")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    res = run_oink_rows(
        a.runs,
        a.seed,
        task_weight=a.task_weight,
        n_collision_pairs=a.pairs,
        d_min=a.d_min,
        enforce_barriers=not a.no_enforce_barriers,
    )
    with out.open("w") as fh:
        for row in res["runs"]:
            fh.write(json.dumps(row) + "\n")
    json.dump(res["summary"], sys.stdout, indent=2)
    print()


if __name__ == "__main__":
    main()
