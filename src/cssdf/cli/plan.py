"""``cssdf plan``: a robot, obstacles (scene YAML, shipped benchmark, cloud .npy or a robometrics
problem), start and goal -> a trajectory file (JSON or CSV with times) and a PNG."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from ..errors import FileFormatError, InvalidInputError, MissingFileError


def _vector(text: str | None, name: str) -> np.ndarray | None:
    if text is None:
        return None
    try:
        return np.array([float(x) for x in text.replace(",", " ").split()])
    except ValueError as exc:
        raise InvalidInputError(f"--{name} must be joint values separated by commas, got '{text}'") from exc


def _obstacles(args, robot):
    """``(scene or None, points, start or None, goal or None)`` from the arguments."""
    from ..scenes import Scene, load_problems  # lazy: import time of the CLI

    dim = robot.workspace_dim
    given = [x for x in (args.scene, args.benchmark, args.cloud, args.problem) if x]
    if len(given) > 1:
        raise InvalidInputError("give one of --scene, --benchmark, --cloud, --problem")
    if args.from_pose and not args.problem:
        raise InvalidInputError("--from-pose plans to a problem's goal pose: give --problem SET --index I")
    if args.problem:
        problems = load_problems(args.problem)
        if not 0 <= args.index < len(problems):
            raise InvalidInputError(f"--index {args.index}: {args.problem} has problems 0 .. {len(problems) - 1}")
        p = problems[args.index]
        # a MotionBenchMaker problem's cloud is its sensors' (scenes/sensors.py), others' the scene's surfaces
        pts = p.points() if "motion_bench_maker" in p.source else p.scene.point_cloud(args.spacing)
        if args.from_pose:
            return p.scene, pts, p.start, p.pose_goal()
        from ..geometry.checker import ExactChecker  # lazy: import time of the CLI

        d = np.asarray(ExactChecker(robot).min_distance(p.goals, p.scene))
        return p.scene, pts, p.start, p.goals[int(np.argmax(d))]
    if args.scene:
        scene = Scene.from_yaml(args.scene)
        return scene, scene.point_cloud(args.spacing), None, None
    if args.benchmark:
        scene = Scene.benchmark(args.benchmark)
        return scene, scene.point_cloud(args.spacing), None, None
    if args.cloud:
        path = Path(args.cloud)
        if not path.is_file():
            raise MissingFileError(f"cloud file {path} does not exist")
        if path.suffix != ".npy":
            raise FileFormatError(f"{path}: clouds are read from .npy files of shape (N, {dim})")
        try:
            pts = np.load(path, allow_pickle=False)
        except ValueError as exc:
            raise FileFormatError(f"{path}: not a readable .npy array ({exc})") from exc
        return None, pts, None, None
    return None, np.zeros((0, dim), np.float32), None, None


def _obstacle_source(args) -> dict:
    """What the plan was given, as the command line named it (planning/trajectory_file.py)."""
    named = {k: getattr(args, k) for k in ("scene", "benchmark", "cloud", "problem") if getattr(args, k)}
    for k in ("scene", "cloud", "problem"):  # files by absolute path: the viewer may run elsewhere
        if k in named and Path(named[k]).is_file():
            named[k] = str(Path(named[k]).resolve())
    if args.problem:
        named["index"] = args.index
    return named | {"spacing": args.spacing} if named else {}


def _plan(args: argparse.Namespace) -> int:
    from ..field.pretrained import load_field  # lazy: import time of the CLI
    from ..planning.figures import planar_figure, swept_spheres_figure  # lazy: import time of the CLI
    from ..planning.ik.target import as_target  # lazy: import time of the CLI
    from ..planning.planner import plan  # lazy: import time of the CLI
    from ..planning.trajectory_file import write_trajectory  # lazy: import time of the CLI
    from ..scenes.primitives import Pose  # lazy: import time of the CLI

    field = load_field(args.model or args.robot or "panda")
    if args.model and args.robot and field.robot.name != args.robot:
        raise InvalidInputError(
            f"--robot {args.robot} and --model {args.model} disagree: the model is for robot '{field.robot.name}' "
            "(give one of them)"
        )
    scene, pts, start, goal = _obstacles(args, field.robot)
    start = _vector(args.start, "start") if args.start else start
    goal = _vector(args.goal, "goal") if args.goal else goal
    frame = args.goal_frame
    if args.goal_pose is not None:
        if args.goal:
            raise InvalidInputError("give one of --goal and --goal-pose")
        goal = Pose.from_matrix(as_target(args.goal_pose, 3).matrix)  # a non-unit quaternion: normalised, warned
    elif isinstance(goal, tuple):  # a problem's goal pose and its frame
        goal, frame = goal[0], frame or goal[1]
    if start is None or goal is None:
        raise InvalidInputError("give --start and --goal or --goal-pose (or --problem with --index)")
    r = plan(
        field,
        start,
        goal,
        pts,
        scene=scene,
        method=args.method,
        margin=args.margin,
        time_limit=args.time_limit,
        seed=args.seed,
        goal_frame=frame,
    )
    out = Path(args.out)
    write_trajectory(out, field.robot, r, _obstacle_source(args))
    png = Path(args.png) if args.png else out.with_suffix(".png")
    if field.robot.workspace_dim == 2:
        planar_figure(field, np.asarray(pts, np.float32), {args.method: r}, png)
    else:
        swept_spheres_figure(field.robot, np.asarray(pts, np.float32), r, png)
    verdict = "verified collision-free" if r.success else f"failed: {r.info.get('reason')}"
    print(
        f"{args.method}: {verdict}; {len(r.waypoints)} waypoints, {r.length:.2f} rad, "
        f"{1e3 * r.planning_time_s:.0f} ms; wrote {out} and {png}"
    )
    return 0 if r.success else 1


def add_plan_command(sub) -> None:
    from ..planning.planner import methods  # lazy: import time of the CLI

    p = sub.add_parser("plan", help="plan a verified trajectory on the field (planar2 or panda)")
    p.add_argument("--robot", help="planar2 or panda (default panda; with --model, it must be the model's robot)")
    p.add_argument("--model", help="a shipped name or checkpoint path (default: the robot's shipped field)")
    p.add_argument("--scene", help="a MoveIt planning-scene YAML (obstacles in the base frame)")
    p.add_argument("--benchmark", help="a shipped MotionBenchMaker scene, e.g. bookshelf_small")
    p.add_argument("--cloud", help="an obstacle cloud, .npy of shape (N, dim), base frame")
    p.add_argument("--problem", help="a robometrics problem set (robometrics-demo or a file); with --index")
    p.add_argument("--index", type=int, default=0)
    p.add_argument("--start", help="joint values, comma-separated")
    p.add_argument("--goal", help="joint values, comma-separated")
    p.add_argument(
        "--goal-pose",
        type=float,
        nargs=7,
        metavar=("X", "Y", "Z", "QX", "QY", "QZ", "QW"),
        help="a tool pose goal in the base frame (m; quaternion x y z w), planned to through cssdf.ik",
    )
    p.add_argument("--goal-frame", help="the frame --goal-pose places (default: the robot's tool frame; cssdf info)")
    p.add_argument("--from-pose", action="store_true", help="with --problem: plan to its goal pose, not its joints")
    p.add_argument("--method", default="safe-opt", help=f"one of: {', '.join(methods())}")
    p.add_argument("--margin", type=float, default=0.01, help="rad of field clearance (ours)")
    p.add_argument("--time-limit", type=float, default=5.0)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--spacing", type=float, default=0.03, help="m between cloud points sampled on scene primitives")
    p.add_argument("--out", default="trajectory.json", help=".json or .csv")
    p.add_argument("--png", help="default: the --out path with .png")
    p.set_defaults(func=_plan)
