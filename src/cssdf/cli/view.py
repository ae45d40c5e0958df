"""``cssdf view``: a robot and its field, a scene or cloud, a plan or an MPC episode in the browser
(viewer/viewer.py); ``--record`` writes the offline HTML, ``--screenshot`` a PNG through headless
Chromium; otherwise it serves until Ctrl-C (or ``--serve-for`` seconds)."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from ..errors import FileFormatError, InvalidInputError, RobotMismatchError
from .plan import _obstacles, _vector


def _scene_arguments(args) -> argparse.Namespace:
    """``--scene NAME|YAML`` / ``--cloud`` / ``--problem`` as ``cssdf plan``'s obstacle arguments."""
    scene = args.scene
    is_file = scene is not None and (Path(scene).suffix in (".yaml", ".yml") or Path(scene).is_file())
    return argparse.Namespace(
        scene=scene if is_file else None,
        benchmark=None if is_file else scene,
        cloud=args.cloud,
        problem=args.problem,
        index=args.index,
        spacing=args.spacing,
        from_pose=False,
    )


def _view(args: argparse.Namespace) -> int:
    from ..planning.trajectory_file import read_trajectory  # lazy: import time of the CLI
    from ..viewer.episode import MPCEpisode  # lazy: import time of the CLI
    from ..experiments.mpc import logged_command  # lazy: import time of the CLI
    from ..viewer import view_target  # lazy: import time of the CLI
    from ..viewer.viewer import Viewer  # lazy: import time of the CLI

    if not 0 < args.port < 65536:
        raise InvalidInputError(f"--port must be 1 .. 65535, got {args.port}")
    alone = [
        f
        for f, needs, v in (("--time", args.plan, args.time), ("--step", args.mpc, args.step))
        if v is not None and not needs
    ]
    if alone:
        raise InvalidInputError(f"{alone[0]} goes with {'--plan' if alone[0] == '--time' else '--mpc'}")
    if args.q and (args.plan or args.mpc):
        raise InvalidInputError(
            "--q sets the configuration shown without a plan or episode (--time / --step with them)"
        )
    trajectory = read_trajectory(args.plan) if args.plan else None
    is_episode = bool(args.mpc) and Path(args.mpc).suffix.lower() == ".npz"
    log_robot = logged_command(args.mpc).robot if args.mpc and not is_episode else None
    name = args.target or (trajectory.robot if trajectory else None) or log_robot or "panda"
    episode = MPCEpisode.load(args.mpc) if is_episode else None
    if episode is not None and not args.target:
        name = episode.robot
    target = view_target(name)
    robot = getattr(target, "robot", target)
    if trajectory is not None:
        trajectory = read_trajectory(args.plan, robot)  # for another robot: a typed error naming both
    if log_robot is not None and log_robot != robot.name:
        raise RobotMismatchError(f"{args.mpc} is a run log of robot '{log_robot}', not of '{robot.name}'")
    if episode is not None and episode.robot != robot.name:
        raise RobotMismatchError(f"{args.mpc} is an MPC episode of robot '{episode.robot}', not of '{robot.name}'")
    if log_robot is not None:
        print(f"cssdf view: simulating run {args.run} of {args.mpc} again (its draw, controller and noise)")
        episode = MPCEpisode.from_log(args.mpc, args.horizon, args.run)
    if episode is not None and args.save_episode:
        print(f"wrote {episode.save(args.save_episode)}")
    given = any((args.scene, args.cloud, args.problem))
    if not given and trajectory is not None and trajectory.obstacles:  # the cell the plan was made in
        o = trajectory.obstacles
        args.scene = o.get("scene") or o.get("benchmark")
        args.cloud, args.problem = o.get("cloud"), o.get("problem")
        try:
            args.index, args.spacing = int(o.get("index", args.index)), float(o.get("spacing", args.spacing))
        except (TypeError, ValueError) as exc:
            raise FileFormatError(f"{args.plan}: its obstacles' index and spacing must be numbers ({exc})") from exc
    scene, cloud, start, _ = _obstacles(_scene_arguments(args), robot)
    if episode is not None and not any((args.scene, args.cloud, args.problem)):
        cloud = episode.static_points
    q = _vector(args.q, "q") if args.q else start
    viewer = Viewer(target, scene=scene, cloud=cloud, q=q, host=args.host, port=args.port)
    try:
        if trajectory is not None:
            viewer.show_trajectory(trajectory)
            if args.time is not None:
                viewer.at_time(args.time)
        if episode is not None:
            viewer.show_episode(episode)
            if args.step is not None:
                viewer.at_step(args.step)
        if args.record:
            print(f"wrote {viewer.save_html(args.record)} (opens from disk in a browser)")
        if args.screenshot:
            from ..viewer.browser import HeadlessChromium  # lazy: import time of the CLI

            with HeadlessChromium(width=args.width, height=args.height) as browser:
                browser.open(viewer.url)
                browser.wait_for_scene(("/robot",))
                browser.screenshot(args.screenshot)
            print(f"wrote {args.screenshot}")
        if (args.record or args.screenshot) and args.serve_for is None:
            return 0
        print("cssdf view: Ctrl-C stops the server", flush=True)
        t0 = time.monotonic()
        while args.serve_for is None or time.monotonic() - t0 < args.serve_for:
            time.sleep(0.2)
        return 0
    except KeyboardInterrupt:
        print("\ncssdf view: stopped (Ctrl-C)", flush=True)
        return 0
    finally:
        viewer.close()


def add_view_command(sub) -> None:
    p = sub.add_parser("view", help="a robot, its field, a scene, a plan or an MPC episode in the browser")
    p.add_argument(
        "target", nargs="?", help="a shipped field or robot (planar2, panda, ur5) or a checkpoint path (default: panda)"
    )
    p.add_argument("--scene", help="a shipped scene by name (bookshelf_small, ...) or a MoveIt scene YAML")
    p.add_argument("--cloud", help="an obstacle cloud, .npy of shape (N, dim), base frame")
    p.add_argument("--problem", help="a problem set (robometrics-demo or a problem file); with --index")
    p.add_argument("--index", type=int, default=0)
    p.add_argument("--spacing", type=float, default=0.02, help="m between cloud points sampled on a scene")
    p.add_argument(
        "--q", help="the configuration shown, joint values comma-separated (default: home, or the problem's start)"
    )
    p.add_argument("--plan", help="a trajectory file cssdf plan wrote (.json): played back with its clearance")
    p.add_argument("--time", type=float, help="with --plan: the time shown first (s)")
    p.add_argument("--mpc", help="an MPC run log (cssdf experiment mpc's .jsonl: --run, --horizon) or an episode .npz")
    p.add_argument("--run", type=int, default=0, help="with a run log: the run of its draw (0-based)")
    p.add_argument("--horizon", type=int, help="with a run log: the horizon (default: its first)")
    p.add_argument("--step", type=int, help="with --mpc: the step shown first")
    p.add_argument("--save-episode", help="with --mpc LOG: also save the simulated episode (.npz)")
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, default=8080, help="the first port tried (in use: the next free one)")
    p.add_argument("--record", help="write the offline HTML recording here (no server needed to open it)")
    p.add_argument("--screenshot", help="write a PNG of the page here (headless Chromium)")
    p.add_argument("--width", type=int, default=1200)
    p.add_argument("--height", type=int, default=800)
    p.add_argument("--serve-for", type=float, help="serve this many seconds, then stop (default: until Ctrl-C)")
    p.set_defaults(func=_view)
