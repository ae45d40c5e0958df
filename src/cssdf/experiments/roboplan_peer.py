"""A peer planner for the planning comparisons: roboplan 0.7.0 (RRT-Connect + shortcutting + TOPP-RA).

roboplan (github.com/open-planning/roboplan, ``pip install roboplan==0.7.0``; not a cssdf dependency) is a
C++ planning library on pinocchio + coal with Python bindings: ``roboplan.core`` (``Scene``, geometry
wrappers, ``PathShortcutter``), ``roboplan.rrt`` (``RRT``, ``RRTOptions``) and ``roboplan.toppra``
(``PathParameterizerTOPPRA``). ``RoboplanPeer`` builds one roboplan scene per robot + obstacles:

- the robot from its URDF (meshes resolved against example-robot-data's ``share`` folder) and SRDF (its
  groups and disabled self pairs); the joints outside the planning group (the Panda's fingers) are set to
  their locked values (``PANDA_LOCKED``: 0.04 m open) and stay there;
- the obstacles, in the robot's base frame (``base_link``, ``panda_link0``, which is roboplan's
  ``universe`` for example-robot-data's Panda; a base placed elsewhere is composed in), EITHER a cssdf
  ``Scene`` (boxes, spheres, cylinders added as roboplan's own primitives) OR a point cloud ``(N, 3)``
  made an octree of ``resolution``-sized voxels (each point's voxel is occupied: the voxels of
  ``coal.makeOctree``, handed to ``roboplan.core.OcTree`` as coal's ``toBoxes()`` rows
  ``[x, y, z, size, occupancy, threshold]``);
- the checked pairs: robot-obstacle and robot-robot (the SRDF's), never obstacle-obstacle, and not the
  mount links (``panda_link0``) against obstacles -- the pairs cssdf's ``ExactChecker`` checks (its
  ``fixed_links=False``: a stand under the base touches the base by construction).

``plan(start, goal)`` times RRT-Connect + shortcutting + TOPP-RA with ``time.perf_counter`` (the scene
and octree are built once, their time is ``build_time_s``). roboplan's robot geometry is the collision
meshes themselves (coal BVHs), cssdf's exact checker uses their convex hulls, which contain them: a
roboplan path can touch a hull where it misses the mesh (rare: it shows up as self-collision). roboplan
0.7.0 exposes no count of collision checks; ``PeerResult.tree_nodes`` (the two RRT trees' sizes) is the
effort it does expose.
"""

from __future__ import annotations

import math
import os
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InvalidInputError, MissingDependencyError
from ..robots.motion import ACCELERATION
from ..robots.registry import registered_urdf
from ..robots.urdf import example_robot_data_dir
from ..scenes.primitives import Box, Cylinder, Sphere
from ..scenes.scene import Scene

PANDA_SRDF = "srdf/panda.srdf"  # beside urdf/ in example-robot-data's panda_description
TOPPRA_MODES = ("hermite", "cubic", "adaptive", "linear_blend")
OCCUPANCY = 0.97  # the probability each occupied voxel gets (coal.makeOctree's saturated value)
OCCUPANCY_THRESHOLD = 0.5  # octomap's default: a voxel above it is occupied
_OBSTACLE_COLOR = np.array([0.5, 0.5, 0.5, 1.0])


@dataclass(frozen=True)
class RoboplanOptions:
    """What roboplan exposes that matters for the comparison; defaults as roboplan's Python RRT examples.

    RRT (``RRTOptions``): ``time_limit_s`` is ``max_planning_time`` (RRT only: shortcutting and TOPP-RA come
    after it); ``max_connection_distance`` (the RRT "range", rad; example_rrt.py: 1.0) and
    ``collision_check_step_size`` (edges are checked at this configuration-space step, rad; 0.05), checked
    by bisection -- between two checks a path can graze an obstacle (robometrics problem 0: ~0.1 mm deep
    on 1-3 of its 18 paths, as ``densify(path, 0.01)`` sees; none at 0.02 or 0.01). ``max_nodes``:
    roboplan's default is 1000, a cap that ends hard searches long before 5 s, so it is raised here and the
    time limit decides. Shortcutting (``PathShortcuttingOptions``): ``shortcut_max_iters`` random tries
    (roboplan's default, 100), early stop after ``shortcut_convergence_iters`` failed ones, collision
    checked at ``collision_check_step_size``. TOPP-RA (``TOPPRAOptions``): samples every ``toppra_dt`` s;
    ``toppra_mode`` ``"hermite"`` (roboplan's default: straight joint-space segments with a stop at every
    waypoint, the path exactly), or ``"cubic"``, ``"adaptive"``, ``"linear_blend"`` (smoother, leave the
    waypoints' segments: roboplan collision-checks them and falls back to Hermite). Hermite's sampled
    accelerations jump past the limits at the waypoints' stops (up to ~1.6x in the reported values, ~1.07x
    by finite differences); the velocities stay within ~0.2 %. URDFs carry no acceleration limits:
    ``max_acceleration`` (rad/s^2, one per joint in ``joint_names`` order) defaults to the ones cssdf's
    trajectories obey (``cssdf.robots.motion.ACCELERATION["panda"]``, Franka's datasheet). ``seed`` seeds
    the RRT and the shortcutter on every ``plan`` (reproducible runs). ``octree_resolution`` (m): the voxel
    size of a point-cloud obstacle, ``None``: the cloud's spacing (median nearest-neighbour distance).
    """

    time_limit_s: float = 5.0
    rrt_connect: bool = True
    max_connection_distance: float = 1.0
    collision_check_step_size: float = 0.05
    collision_check_use_bisection: bool = True
    goal_biasing_probability: float = 0.15  # plain RRT only: RRT-Connect ignores it
    max_nodes: int = 100_000
    shortcut: bool = True
    shortcut_max_iters: int = 100
    shortcut_convergence_iters: int = 20
    toppra: bool = True
    toppra_dt: float = 0.01
    toppra_mode: str = "hermite"
    velocity_scale: float = 1.0
    acceleration_scale: float = 1.0
    max_acceleration: tuple[float, ...] | None = ACCELERATION["panda"]
    seed: int = 0
    octree_resolution: float | None = None
    group: str = "arm"
    base_link: str = "panda_link0"
    mount_links: tuple[str, ...] = ("panda_link0",)

    def __post_init__(self) -> None:
        for name in ("time_limit_s", "max_connection_distance", "collision_check_step_size", "toppra_dt"):
            _positive(name, getattr(self, name))
        for name in ("velocity_scale", "acceleration_scale"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 0 < v <= 1):
                raise InvalidInputError(f"{name} must be in (0, 1], got {v!r}")
        if self.octree_resolution is not None:
            _positive("octree_resolution", self.octree_resolution)
        if self.toppra_mode not in TOPPRA_MODES:
            raise InvalidInputError(f"toppra_mode must be one of {', '.join(TOPPRA_MODES)}, got {self.toppra_mode!r}")
        for name in ("max_nodes", "shortcut_max_iters"):
            if (
                isinstance(getattr(self, name), bool)
                or not isinstance(getattr(self, name), int)
                or getattr(self, name) < 1
            ):
                raise InvalidInputError(f"{name} must be an integer >= 1, got {getattr(self, name)!r}")
        if self.max_acceleration is not None:
            for a in self.max_acceleration:
                _positive("max_acceleration", a)


@dataclass(frozen=True, eq=False)
class PeerResult:
    """One ``RoboplanPeer.plan``: arrays in the caller's joint order (the planning group, no fingers).

    ``path (K, dof)``: the geometric path after shortcutting (``raw_path``: RRT-Connect's, before it);
    ``trajectory_q (M, dof)`` and ``trajectory_t (M,)``: TOPP-RA's timed samples (empty without TOPP-RA),
    ``duration_s`` their length (nan without). ``planning_time_s``: RRT + shortcut + TOPP-RA, each also
    alone; ``build_time_s``: the scene's obstacles / octree (built once per scene, not per plan).
    """

    success: bool
    path: np.ndarray
    trajectory_q: np.ndarray
    trajectory_t: np.ndarray
    duration_s: float
    planning_time_s: float
    build_time_s: float
    rrt_time_s: float = 0.0
    shortcut_time_s: float = 0.0
    toppra_time_s: float = 0.0
    raw_path: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    tree_nodes: int = 0
    reason: str = ""


def _positive(name: str, v: Any) -> None:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
        raise InvalidInputError(f"{name} must be a finite number > 0, got {v!r}")


def _roboplan():
    try:
        import roboplan.core as core
        import roboplan.rrt as rrt
        import roboplan.simple_ik as sik
        import roboplan.toppra as toppra
    except ImportError as exc:
        raise MissingDependencyError(
            "the roboplan peer needs the roboplan package: pip install 'roboplan==0.7.0'"
        ) from exc
    return core, rrt, toppra, sik


def cloud_spacing(points: np.ndarray) -> float:
    """The median distance from a point of ``points (N, 3)`` to its nearest neighbour (m)."""
    from scipy.spatial import cKDTree

    p = np.asarray(points, dtype=np.float64)
    if len(p) < 2:
        raise InvalidInputError("a cloud's spacing needs at least 2 points: give octree_resolution")
    d, _ = cKDTree(p).query(p, k=2)
    return float(np.median(d[:, 1]))


def voxel_boxes(points: np.ndarray, resolution: float) -> np.ndarray:
    """``(V, 6)`` rows ``[x, y, z, size, occupancy, threshold]`` (coal's ``OcTree.toBoxes()`` layout): the
    centres of the octomap voxels of size ``resolution`` that hold a point (octomap's grid: cell ``k``
    spans ``[k r, (k + 1) r)`` on each axis), as ``coal.makeOctree(points, resolution)`` makes them."""
    _positive("resolution", resolution)
    p = np.asarray(points, dtype=np.float64)
    keys = np.unique(np.floor(p / resolution).astype(np.int64), axis=0)
    out = np.empty((len(keys), 6))
    out[:, :3] = (keys + 0.5) * resolution
    out[:, 3], out[:, 4], out[:, 5] = resolution, OCCUPANCY, OCCUPANCY_THRESHOLD
    return out


def _pose_matrix(obstacle) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = obstacle.pose.rotation
    T[:3, 3] = obstacle.pose.position
    return T


class RoboplanPeer:
    """roboplan's RRT-Connect on one robot + obstacle set (a cssdf ``Scene`` or a point cloud ``(N, 3)``).

    ``RoboplanPeer.panda(obstacles)`` for cssdf's Panda (example-robot-data's URDF and SRDF, fingers locked
    open); the constructor takes any URDF + SRDF whose planning group ``options.group`` drives
    ``joint_names`` (default: the group's own order) and ``locked`` values for every other joint.
    """

    def __init__(
        self,
        urdf: str | os.PathLike,
        srdf: str | os.PathLike | None,
        obstacles: Scene | np.ndarray | None = None,
        *,
        locked: dict[str, float] | None = None,
        joint_names: list[str] | None = None,
        package_paths: list[str | os.PathLike] | None = None,
        options: RoboplanOptions | None = None,
    ) -> None:
        core, rrt, toppra, sik = _roboplan()
        self._core, self._rrt_mod, self._toppra_mod, self._sik = core, rrt, toppra, sik
        self.options = opt = options if options is not None else RoboplanOptions()
        if not isinstance(opt, RoboplanOptions):
            raise InvalidInputError(f"options must be RoboplanOptions, got {type(opt).__name__}")
        t0 = time.perf_counter()
        paths = [str(p) for p in (package_paths if package_paths is not None else [example_robot_data_dir()])]
        scene = core.Scene(Path(urdf).stem, core.loadUrdfSceneDescription(str(urdf), paths))
        if srdf is not None:
            scene.importSrdf(core.loadTextFile(str(srdf)))
        self.scene = scene
        group = scene.getJointGroupInfo(opt.group)  # raises for an unknown group
        self._q_idx = np.asarray(group.q_indices, dtype=np.int64)
        group_names = list(group.joint_names)
        self.joint_names = list(joint_names) if joint_names is not None else group_names
        if sorted(self.joint_names) != sorted(group_names) or len(self._q_idx) != len(group_names):
            raise InvalidInputError(
                f"joint_names {self.joint_names} are not the joints of group '{opt.group}' ({group_names}; "
                "the peer plans single-DOF joints only)"
            )
        self.dof = len(group_names)
        self._to_group = np.array([self.joint_names.index(n) for n in group_names])  # caller -> group order
        self._q_full = self._locked_positions(dict(locked or {}), set(group_names))
        scene.setJointPositions(self._q_full)
        if opt.max_acceleration is not None:
            self._set_accelerations(group_names, opt.max_acceleration)
        self.robot_load_time_s = time.perf_counter() - t0

        t0 = time.perf_counter()
        T_world_base = scene.forwardKinematics(self._q_full, opt.base_link)  # panda_link0: the identity
        self.obstacle_names: list[str] = []
        self.octree_resolution: float | None = None  # a point-cloud obstacle's voxel size (m) and count
        self.octree_voxels = 0
        if isinstance(obstacles, Scene):
            self._add_primitives(obstacles, T_world_base)
        elif obstacles is not None:
            self._add_octree(obstacles, T_world_base)
        off = [(a, b) for i, a in enumerate(self.obstacle_names) for b in self.obstacle_names[i + 1 :]]
        off += [(a, m) for a in self.obstacle_names for m in opt.mount_links]
        if off:
            scene.setCollisions(off, False)
        self._planner = rrt.RRT(
            scene,
            rrt.RRTOptions(
                group_name=opt.group,
                max_nodes=opt.max_nodes,
                max_connection_distance=opt.max_connection_distance,
                collision_check_step_size=opt.collision_check_step_size,
                collision_check_use_bisection=opt.collision_check_use_bisection,
                goal_biasing_probability=opt.goal_biasing_probability,
                max_planning_time=opt.time_limit_s,
                rrt_connect=opt.rrt_connect,
            ),
        )
        self._toppra = toppra.PathParameterizerTOPPRA(scene, opt.group) if opt.toppra else None
        self.build_time_s = time.perf_counter() - t0

    @classmethod
    def panda(
        cls, obstacles: Scene | np.ndarray | None = None, options: RoboplanOptions | None = None
    ) -> "RoboplanPeer":
        """cssdf's Panda: ``registered_urdf("panda")``, its SRDF, the fingers at ``PANDA_LOCKED`` (0.04 m)."""
        urdf, locked = registered_urdf("panda")
        srdf = Path(urdf).parent.parent / PANDA_SRDF
        names = [f"panda_joint{i}" for i in range(1, 8)]  # cssdf's Panda order (robot.chain.joints)
        return cls(urdf, srdf, obstacles, locked=locked, joint_names=names, options=options)

    # ------------------------------------------------------------------ construction
    def _locked_positions(self, locked: dict[str, float], group: set[str]) -> np.ndarray:
        scene = self.scene
        q = np.asarray(scene.getCurrentJointPositions(), dtype=np.float64).copy()
        actuated = scene.getJointNames()  # mimic joints (the Panda's finger 2) follow their leader
        unknown = sorted(set(locked) - set(scene.getJointNamesWithMimics()))
        if unknown:
            raise InvalidInputError(f"locked joints {unknown} are not joints of the URDF")
        for name in actuated:
            if name in group:
                continue
            if name not in locked:
                raise InvalidInputError(
                    f"joint '{name}' is outside group '{self.options.group}': give its locked value"
                )
            info = scene.getJointInfo(name)
            if info.num_position_dofs != 1:
                raise InvalidInputError(f"locked joint '{name}' has {info.num_position_dofs} position DOFs")
            q[int(scene.getJointPositionIndices([name])[0])] = float(locked[name])
        for name, value in locked.items():  # a locked mimic joint must agree with its leader
            mimic = scene.getJointInfo(name).mimic_info
            if mimic is not None and mimic.mimicked_joint_name in locked:
                expect = mimic.scaling * float(locked[mimic.mimicked_joint_name]) + mimic.offset
                if abs(expect - float(value)) > 1e-9:
                    raise InvalidInputError(f"locked joint '{name}' = {value} but it mimics to {expect}")
        return q

    def _set_accelerations(self, group_names: list[str], acc: tuple[float, ...]) -> None:
        if len(acc) != len(group_names):
            raise InvalidInputError(f"max_acceleration needs {len(group_names)} values, got {len(acc)}")
        text = "joint_limits:\n" + "".join(
            f"  {n}:\n    max_acceleration: [{float(acc[self.joint_names.index(n)])!r}]\n" for n in group_names
        )
        with tempfile.TemporaryDirectory() as d:  # roboplan reads joint-limit overrides from a YAML file only
            path = Path(d) / "joint_limits.yaml"
            path.write_text(text)
            self.scene.importJointLimitsFromConfig(self._core.loadJointLimitsConfig(path))

    def _add_primitives(self, obstacles: Scene, T_world_base: np.ndarray) -> None:
        core, scene = self._core, self.scene
        if obstacles.dim != 3:
            raise InvalidInputError(f"the roboplan peer takes a 3-D scene, got a {obstacles.dim}-D one")
        for k, o in enumerate(obstacles.obstacles):
            name = f"obstacle_{k}" + (f"_{o.name}" if o.name else "")
            T = T_world_base @ _pose_matrix(o)
            if isinstance(o, Box):
                scene.addBoxGeometry(name, "universe", core.Box(*(float(v) for v in o.size)), T, _OBSTACLE_COLOR)
            elif isinstance(o, Sphere):
                scene.addSphereGeometry(name, "universe", core.Sphere(float(o.radius)), T, _OBSTACLE_COLOR)
            elif isinstance(o, Cylinder):
                cyl = core.Cylinder(float(o.radius), float(o.height))  # both along the local z axis
                scene.addCylinderGeometry(name, "universe", cyl, T, _OBSTACLE_COLOR)
            else:
                raise InvalidInputError(f"the roboplan peer cannot add a {type(o).__name__}")
            self.obstacle_names.append(name)

    def _add_octree(self, points: np.ndarray, T_world_base: np.ndarray) -> None:
        p = np.asarray(points, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 3:
            raise InvalidInputError(f"a point-cloud obstacle must be (N, 3), got shape {p.shape}")
        if not np.isfinite(p).all():
            raise InvalidInputError("the point cloud holds NaN or inf")
        if len(p) == 0:
            return
        r = self.options.octree_resolution or cloud_spacing(p)
        self.octree_resolution = r
        boxes = voxel_boxes(p, r)
        self.scene.addOcTreeGeometry(
            "octree", "universe", self._core.OcTree(list(boxes), r), T_world_base, _OBSTACLE_COLOR
        )
        self.obstacle_names.append("octree")
        self.octree_voxels = len(boxes)

    # ------------------------------------------------------------------ queries
    def _full(self, q: np.ndarray) -> np.ndarray:
        out = self._q_full.copy()
        out[self._q_idx] = q[self._to_group]
        return out

    def _configuration(self, q, what: str) -> np.ndarray:
        a = np.asarray(q, dtype=np.float64)
        if a.shape != (self.dof,):
            raise InvalidInputError(f"{what} must have shape ({self.dof},), got {a.shape}")
        if not np.isfinite(a).all():
            raise InvalidInputError(f"{what} holds NaN or inf")
        return a

    def collides(self, q) -> bool:
        """Whether roboplan's scene has a checked pair in collision at ``q (dof,)`` (caller's order)."""
        return bool(self.scene.hasCollisions(self._full(self._configuration(q, "q"))))

    def _from_group(self, positions) -> np.ndarray:
        a = np.asarray(positions, dtype=np.float64).reshape(-1, self.dof)
        out = np.empty_like(a)
        out[:, self._to_group] = a
        return out

    def ik(self, pose: np.ndarray, frame: str, start, tol: tuple[float, float], seed: int, restarts: int = 20):
        """roboplan's ``SimpleIk`` (damped pseudo-inverse steps with random restarts, collision-checked
        against this peer's obstacles): ``pose (4, 4)`` of ``frame`` in the base frame, from ``start
        (dof,)``, to ``tol`` (m, rad; its error norms), ``restarts`` random restarts after the start ->
        ``(q (dof,) or None, seconds)``."""
        core, sik = self._core, self._sik
        opts = sik.SimpleIkOptions(
            group_name=self.options.group, max_linear_error_norm=float(tol[0]),
            max_angular_error_norm=float(tol[1]), max_restarts=int(restarts), max_time=10.0, check_collisions=True,
        )  # fmt: skip
        solver = sik.SimpleIk(self.scene, opts)
        solver.setRngSeed(int(seed))
        names = [self.joint_names[i] for i in self._to_group]
        q0 = self._configuration(start, "start")
        sol = core.JointConfiguration(names, q0[self._to_group])
        goal = core.CartesianConfiguration(self.options.base_link, frame, np.asfortranarray(pose, dtype=np.float64))
        self.scene.setJointPositions(self._q_full)
        t = time.perf_counter()
        ok = solver.solveIk(goal, core.JointConfiguration(names, q0[self._to_group]), sol)
        dt = time.perf_counter() - t
        return (self._from_group(sol.positions)[0] if ok else None), dt

    def plan(self, start, goal, seed: int | None = None) -> PeerResult:
        """RRT-Connect from ``start`` to ``goal`` (``(dof,)``, caller's order), then shortcutting and TOPP-RA
        as the options say. A failure (no path in the time limit, a start or goal in collision, TOPP-RA
        failing) is ``success=False`` with roboplan's message in ``reason``."""
        core, toppra = self._core, self._toppra_mod
        opt = self.options
        q0, q1 = self._configuration(start, "start"), self._configuration(goal, "goal")
        seed = opt.seed if seed is None else int(seed)
        group_names = [self.joint_names[i] for i in self._to_group]
        a = core.JointConfiguration(group_names, q0[self._to_group])
        b = core.JointConfiguration(group_names, q1[self._to_group])
        self.scene.setJointPositions(self._q_full)  # the locked joints, whatever ran before
        self._planner.setRngSeed(seed)
        empty = np.zeros((0, self.dof))
        times = {"rrt": 0.0, "shortcut": 0.0, "toppra": 0.0}
        raw = path = empty
        traj_q, traj_t, duration = empty, np.zeros(0), math.nan
        reason = ""
        t_all = time.perf_counter()
        try:
            t = time.perf_counter()
            jp = self._planner.plan(a, b)
            times["rrt"] = time.perf_counter() - t
            raw = path = self._from_group(jp.positions)
            if opt.shortcut:
                t = time.perf_counter()
                shortcutter = core.PathShortcutter(
                    self.scene,
                    core.PathShortcuttingOptions(
                        group_name=opt.group,
                        max_step_size=opt.collision_check_step_size,
                        max_iters=opt.shortcut_max_iters,
                        seed=seed,
                        max_convergence_iters=opt.shortcut_convergence_iters,
                    ),
                )
                jp = shortcutter.shortcut(jp)
                times["shortcut"] = time.perf_counter() - t
                path = self._from_group(jp.positions)
            if self._toppra is not None:
                t = time.perf_counter()
                mode = {
                    "hermite": toppra.SplineFittingMode.Hermite,
                    "cubic": toppra.SplineFittingMode.Cubic,
                    "adaptive": toppra.SplineFittingMode.Adaptive,
                    "linear_blend": toppra.SplineFittingMode.LinearBlend,
                }[opt.toppra_mode]
                traj = self._toppra.generate(
                    jp,
                    toppra.TOPPRAOptions(
                        dt=opt.toppra_dt,
                        mode=mode,
                        velocity_scale=float(opt.velocity_scale),
                        acceleration_scale=float(opt.acceleration_scale),
                    ),
                )
                times["toppra"] = time.perf_counter() - t
                traj_q = self._from_group(traj.positions)
                traj_t = np.asarray(traj.times, dtype=np.float64)
                duration = float(traj_t[-1] - traj_t[0]) if len(traj_t) else math.nan
        except (RuntimeError, ValueError) as exc:  # roboplan reports a failed plan / parameterization so
            reason = str(exc) or type(exc).__name__
        planning = time.perf_counter() - t_all
        start_nodes, goal_nodes = self._planner.getNodes()
        return PeerResult(
            success=not reason,
            path=path,
            trajectory_q=traj_q,
            trajectory_t=traj_t,
            duration_s=duration,
            planning_time_s=planning,
            build_time_s=self.build_time_s,
            rrt_time_s=times["rrt"],
            shortcut_time_s=times["shortcut"],
            toppra_time_s=times["toppra"],
            raw_path=raw,
            tree_nodes=len(start_nodes) + len(goal_nodes),
            reason=reason,
        )
