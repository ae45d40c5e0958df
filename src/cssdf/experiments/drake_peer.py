"""The TrajOpt-class peer for the planning comparison: Drake's ``KinematicTrajectoryOptimization`` with
minimum-distance constraints, solved by SNOPT (``pip install drake==1.51.1``, the ``peers`` extra; not a
cssdf dependency).

``DrakeKTOPeer(robot, scene, options)`` builds one Drake ``MultibodyPlant`` + ``SceneGraph`` per robot and
scene (outside the plans' time: ``build_time_s``):

- the robot from its kinematic chain (a URDF written from ``robot.chain``: every joint's placement, axis
  and limits; no meshes), its geometry **the sphere model** -- the robot CHOMP, STOMP and our field
  plan with -- each sphere on its joint's body; only the sphere pairs the robot's model checks collide
  with each other, and the base's spheres never meet obstacles (the mount rule of our exact checker);
- the scene's boxes, cylinders and spheres as Drake's own shapes on the world body (exact, no grid).

``plan(start, goal)``: a B-spline (``control_points``, order 4) from the straight line (or an initial
path), minimising ``duration_weight`` * duration + ``length_weight`` * path length under the joint limits,
the velocity and acceleration limits (``robots/motion.py``), rest at both ends, and
``MinimumDistanceLowerBoundConstraint`` at ``collision_samples`` normalised times. Its bound is 0, or the
least signed distance of the given start or goal where that is negative: one bound for every pair, so a
looser allowance than CHOMP's and STOMP's per-sphere one (the conservative spheres often call a goal a
few mm from a shelf colliding where the meshes are free). Success is SNOPT's; the output is the B-spline
sampled at ``output_samples`` times, timed time-optimally along its path under the same limits as every
other row (the spline's own duration in ``info``), and judged by the experiment's exact checker.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from .._arrays import check_count, check_number
from ..errors import InvalidInputError, MissingDependencyError, RobotModelError
from ..planning.baselines.trajectory import BaselineResult, check_ends, initial_trajectory, timed_result
from ..robots.motion import motion_limits
from ..robots.robot import Robot
from ..scenes.primitives import Box, Cylinder, Sphere
from ..scenes.scene import Scene


@dataclass(frozen=True)
class DrakeKTOOptions:
    """``control_points`` of the order-4 B-spline; ``collision_samples``: normalised times where the
    minimum-distance constraint holds; ``influence_offset`` (m): pairs within the bound + this count;
    ``duration_weight`` / ``length_weight``: the costs; ``time_limit_s``: SNOPT's time limit;
    ``major_iterations``: SNOPT's major iteration limit; ``output_samples``: times the output is sampled at."""

    control_points: int = 16
    collision_samples: int = 50
    influence_offset: float = 0.05
    duration_weight: float = 1.0
    length_weight: float = 1.0
    time_limit_s: float = 5.0
    major_iterations: int = 500
    output_samples: int = 400

    def __post_init__(self) -> None:
        check_count("control_points", self.control_points, 5)
        check_count("collision_samples", self.collision_samples, 2)
        check_count("major_iterations", self.major_iterations, 1)
        check_count("output_samples", self.output_samples, 2)
        check_number("influence_offset", self.influence_offset, True, "m")
        check_number("time_limit_s", self.time_limit_s, True, "s")
        check_number("duration_weight", self.duration_weight, False, "a weight")
        check_number("length_weight", self.length_weight, False, "a weight")


def require_drake():
    """The pydrake modules the peer uses, or a ``MissingDependencyError`` saying how to install drake."""
    try:
        import pydrake.geometry as geometry
        import pydrake.math as dmath
        import pydrake.multibody.inverse_kinematics as ik
        import pydrake.multibody.parsing as parsing
        import pydrake.multibody.plant as mplant
        import pydrake.planning as planning
        import pydrake.solvers as solvers
        import pydrake.systems.framework as framework
        import pydrake.trajectories as trajectories
    except ImportError as exc:
        raise MissingDependencyError(
            "the Drake peer needs the drake package: pip install 'drake==1.51.1' (cssdf's 'peers' extra)"
        ) from exc
    return geometry, dmath, ik, parsing, mplant, planning, solvers, framework, trajectories


def chain_urdf(robot: Robot) -> str:
    """A URDF of ``robot``'s kinematic chain: links ``b0`` (the base) .. ``bJ``, joint j between
    ``b{parent + 1}`` and ``b{j + 1}`` at its placement, with its axis and limits; no geometry."""
    lo, hi = robot.lower.double().numpy(), robot.upper.double().numpy()
    inertial = (
        '<inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>'
    )
    parts = [f'<robot name="{robot.name}_chain">']
    parts += [f'<link name="b{k}">{inertial}</link>' for k in range(robot.dof + 1)]
    for j, spec in enumerate(robot.chain.joints):
        T = spec.T_parent_joint
        xyz = " ".join(f"{v:.17g}" for v in T[:3, 3])
        rpy = " ".join(f"{v:.17g}" for v in _rpy(T[:3, :3]))
        axis = " ".join(f"{v:.17g}" for v in spec.axis)
        parts.append(
            f'<joint name="{spec.name}" type="{spec.kind}"><parent link="b{spec.parent + 1}"/>'
            f'<child link="b{j + 1}"/><origin xyz="{xyz}" rpy="{rpy}"/><axis xyz="{axis}"/>'
            f'<limit lower="{lo[j]:.17g}" upper="{hi[j]:.17g}" effort="100" velocity="10"/></joint>'
        )
    parts.append("</robot>")
    return "".join(parts)


def _rpy(R: np.ndarray) -> tuple[float, float, float]:
    """URDF roll-pitch-yaw (``R = Rz(y) Ry(p) Rx(r)``) of a rotation matrix."""
    cos_pitch = math.hypot(R[0, 0], R[1, 0])
    pitch = math.atan2(-R[2, 0], cos_pitch)  # well conditioned near +-pi/2, where asin is not
    if cos_pitch > 1e-9:
        roll = math.atan2(R[2, 1], R[2, 2])
        yaw = math.atan2(R[1, 0], R[0, 0])
    else:  # gimbal lock: yaw absorbs the roll
        roll = 0.0
        yaw = math.atan2(-R[0, 1], R[1, 1])
    return roll, pitch, yaw


class DrakeKTOPeer:
    """Drake's kinematic trajectory optimisation on ``robot``'s sphere model among ``scene``'s primitives."""

    def __init__(self, robot: Robot, scene: Scene, options: DrakeKTOOptions = DrakeKTOOptions()) -> None:
        if robot.workspace_dim != 3 or scene.dim != 3:
            raise InvalidInputError("the Drake peer takes a 3-D robot and scene")
        t0 = time.perf_counter()
        geometry, dmath, _, parsing, mplant, _, _, framework, _ = require_drake()
        self.robot, self.scene, self.options = robot, scene, options
        builder = framework.DiagramBuilder()
        plant, scene_graph = mplant.AddMultibodyPlantSceneGraph(builder, 0.0)
        parsing.Parser(plant).AddModelsFromString(chain_urdf(robot), "urdf")
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("b0"))
        friction = mplant.CoulombFriction(0.5, 0.5)
        radius = robot.sphere_radius.double().numpy()
        bodies = robot.sphere_body.numpy()
        ids = []
        for s in range(robot.num_spheres):
            body = plant.GetBodyByName(f"b{bodies[s] + 1}")
            X = dmath.RigidTransform(robot.sphere_local[s])
            ids.append(plant.RegisterCollisionGeometry(body, X, geometry.Sphere(radius[s]), f"s{s}", friction))
        obstacles = []
        for k, o in enumerate(scene.obstacles):
            X = dmath.RigidTransform(dmath.RotationMatrix(np.asarray(o.pose.rotation)), np.asarray(o.pose.position))
            shape = _shape(geometry, o)
            obstacles.append(plant.RegisterCollisionGeometry(plant.world_body(), X, shape, f"o{k}", friction))
        plant.Finalize()
        checked = {tuple(sorted(p)) for p in robot.self_collision_pairs.numpy().tolist()}
        parents = [j.parent for j in robot.chain.joints]
        for i, j in checked:  # Drake filters the pairs of bodies a joint connects, with no way back here
            bi, bj = int(bodies[i]), int(bodies[j])
            if (bi >= 0 and parents[bi] == bj) or (bj >= 0 and parents[bj] == bi):
                raise RobotModelError(
                    f"robot '{robot.name}': spheres {i} and {j} are a checked pair on bodies a joint connects; "
                    "Drake would drop it"
                )
        decl = geometry.CollisionFilterDeclaration()
        for i in range(robot.num_spheres):
            for j in range(i + 1, robot.num_spheres):
                if (i, j) not in checked:
                    decl.ExcludeBetween(geometry.GeometrySet(ids[i]), geometry.GeometrySet(ids[j]))
        fixed = [ids[s] for s in range(robot.num_spheres) if not robot.moves_mask().numpy()[s].any()]
        if fixed and obstacles:
            decl.ExcludeBetween(geometry.GeometrySet(fixed), geometry.GeometrySet(obstacles))
        scene_graph.collision_filter_manager().Apply(decl)
        self._diagram = builder.Build()
        self._context = self._diagram.CreateDefaultContext()
        self._plant = plant
        self._plant_context = plant.GetMyMutableContextFromRoot(self._context)
        self._query_port = plant.get_geometry_query_input_port()
        self.build_time_s = time.perf_counter() - t0

    def min_distance(self, q: np.ndarray) -> float:
        """The least signed distance over the checked pairs at ``q (dof,)`` (m; +inf with none in range)."""
        self._plant.SetPositions(self._plant_context, np.asarray(q, dtype=np.float64))
        qo = self._query_port.Eval(self._plant_context)
        pairs = qo.ComputeSignedDistancePairwiseClosestPoints(1.0)
        return min((p.distance for p in pairs), default=math.inf)

    def plan(self, start, goal, *, initial_path: np.ndarray | None = None) -> BaselineResult:
        """Optimise from ``start (dof,)`` to ``goal (dof,)``; ``initial_path (K, dof)`` replaces the straight
        line as the initial guess."""
        t0 = time.perf_counter()
        _, _, ik, _, _, planning, solvers, _, trajectories = require_drake()
        robot, o = self.robot, self.options
        start, goal = check_ends(robot, start, goal)
        lim = motion_limits(robot)
        bound = min(0.0, self.min_distance(start), self.min_distance(goal))
        guess = initial_trajectory(start, goal, o.control_points - 2, initial_path)
        span = np.abs(np.diff(guess, axis=0)).sum(axis=0)
        duration0 = max(0.5, float(np.max(span / lim.velocity)) * 1.5)
        trajopt = planning.KinematicTrajectoryOptimization(robot.dof, o.control_points, 4, duration0)
        prog = trajopt.get_mutable_prog()
        trajopt.AddDurationCost(o.duration_weight)
        trajopt.AddPathLengthCost(o.length_weight)
        trajopt.AddPositionBounds(lim.lower, lim.upper)
        trajopt.AddVelocityBounds(-lim.velocity, lim.velocity)
        trajopt.AddAccelerationBounds(-lim.acceleration, lim.acceleration)
        trajopt.AddDurationConstraint(0.05, 60.0)
        trajopt.AddPathPositionConstraint(start, start, 0.0)
        trajopt.AddPathPositionConstraint(goal, goal, 1.0)
        zero = np.zeros(robot.dof)
        trajopt.AddPathVelocityConstraint(zero, zero, 0.0)
        trajopt.AddPathVelocityConstraint(zero, zero, 1.0)
        constraint = ik.MinimumDistanceLowerBoundConstraint(
            self._plant, bound, self._plant_context, None, o.influence_offset
        )
        for s in np.linspace(0.0, 1.0, o.collision_samples + 2)[1:-1]:
            trajopt.AddPathPositionConstraint(constraint, float(s))
        basis = trajopt.basis()
        trajopt.SetInitialGuess(trajectories.BsplineTrajectory(basis, [row.reshape(-1, 1) for row in guess]))
        snopt = solvers.SnoptSolver()
        opts = solvers.SolverOptions()
        opts.SetOption(snopt.solver_id(), "Time limit", float(o.time_limit_s))
        opts.SetOption(snopt.solver_id(), "Major iterations limit", int(o.major_iterations))
        result = snopt.Solve(prog, None, opts)
        traj = trajopt.ReconstructTrajectory(result)
        samples = np.linspace(traj.start_time(), traj.end_time(), o.output_samples)
        path = np.stack([traj.value(t).ravel() for t in samples])
        path[0], path[-1] = start, goal
        success = bool(result.is_success())
        reason = "" if success else str(result.get_solution_result()).split(".")[-1]
        info = {
            "bound": bound,
            "snopt_info": int(result.get_solver_details().info),
            "spline_duration_s": float(traj.end_time() - traj.start_time()),
        }
        # timed like every other row (time-optimal along the path under the same limits); the spline's own
        # duration, which meets the limits on its control points, is kept in info. SNOPT's details hold its
        # exit code, not its iteration count.
        return timed_result(robot, "drake-kto", path, success, t0, None, float(result.get_optimal_cost()), reason, info)


def _shape(geometry, o):
    """Drake's shape of a cssdf primitive (its pose is the caller's)."""
    if isinstance(o, Box):
        return geometry.Box(*np.asarray(o.size, dtype=np.float64))
    if isinstance(o, Cylinder):
        return geometry.Cylinder(float(o.radius), float(o.height))
    if isinstance(o, Sphere):
        return geometry.Sphere(float(o.radius))
    raise InvalidInputError(f"the Drake peer takes boxes, cylinders and spheres, not a {type(o).__name__}")
