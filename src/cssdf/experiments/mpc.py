"""``cssdf experiment mpc --robot planar2|panda``: the safe MPC among a moving obstacle (paper Table
"MPC online control"), for H in {1, 10, 50, 100}.

Runs (seeded, ``make_runs``):
- ``planar2``: the paper's 0.3 m square moving leftward (-x) at 0.5-1 m/s across the arm's nominal motion
  from a start to a goal, no static obstacle; the cloud is its outline at 5 cm.
- ``panda``: a forearm-sized box (0.1 x 0.1 x 0.3 m) moving horizontally at 0.2-0.5 m/s in a random
  direction across the nominal motion, inside the shared ``table_pick`` scene (its cloud at 3 cm); the
  box is seen as a depth camera behind the robot at (-0.6, 0, 1.3) m would (near faces only, 1 cm spacing,
  3 mm noise, up to 30 % of points missing per frame, so the count changes every frame), refreshed every
  step (100 Hz); the cloud counts the space the returns hide as occupied within 10 cm of them (``fill_shadow``, on
  a 2 cm grid; the space the seen faces hide). A camera behind the robot sees the
  faces the arm meets first; what the fill covers and what it does not: docs/control.md, Occlusion.
  The controller gets the static scene's cloud (the cell's map) and the camera's points as two clouds
  (``Setting.separate``), so the table and the box each have a barrier (control/barrier.py).
Timing: the nominal motion (the same MPC with no moving obstacle) is simulated first; the obstacle is
placed to pass through a sphere of the arm's outer links at a random moment of it, travelling ``TRAVEL``
before and after that point (it appears and leaves), and a run is kept only if the obstacle appears at
least ``APPEAR_CLEAR`` from the robot, passes ``INNER_CLEAR`` from the inner links (joints 1 .. dof/2 move
them too slowly to dodge: runs where it swept through the shoulder collided at every horizon), and the
nominal motion collides with it (tracking alone collides).
Metrics (exact checker, every step and between steps): CR (share of steps in collision), runs with any
collision, MCI (largest joint speed, rad/s), CF (loop rate: 1 / mean time of ``mpc.step``, field query
and QP included), goal reached after the obstacle has passed (within 0.02 rad), time to goal.
"""

from __future__ import annotations

import argparse
import json
import shlex
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from ..control.figures import run_figure, run_gif
from ..control.mpc import LOOKAHEAD, SafeMPC
from ..control.simulate import Episode, MovingObstacle, Sensor, run_episode, skip_episode
from ..errors import FileFormatError, InvalidInputError, MissingFileError
from ..field.pretrained import load_field
from ..geometry.checker import ExactChecker
from ..scenes.scene import Scene
from .controller_flags import add_mpc_run_flags, controller_keywords
from .mpc_tables import (
    HORIZONS,
    Row,
    command_line,
    log_header,
    log_row,
    logged_runs,
    read_logs,
    table_command,
    write_table,
)

DT = 0.01
TRAVEL = {2: 1.5, 3: 0.5}  # m the obstacle travels to the crossing point and beyond it before it leaves
APPEAR_CLEAR = {2: 0.5, 3: 0.2}  # m between the robot and the obstacle when it appears
INNER_CLEAR = 0.15  # m: the obstacle's path keeps this far from the inner links of the nominal motion
CAMERA = np.array([-0.6, 0.0, 1.3])
# m: the space the camera's returns hide counted as occupied within SHADOW of them (scenes/shadow.py; the
# box's smaller side: with a side face in view every hidden point of the box is that close to a return),
# on a grid of SHADOW_STEP: without it the arm met a face the camera never saw (docs/control.md, Occlusion)
SHADOW, SHADOW_STEP = 0.10, 0.02


@dataclass(frozen=True)
class Run:
    start: np.ndarray
    goal: np.ndarray
    obstacle: MovingObstacle


@dataclass(frozen=True)
class Setting:
    robot: str
    static: Scene
    static_points: np.ndarray
    sensor: Sensor
    duration: float
    voxel: float | None = None  # m: the controller's voxel downsampling of the cloud (SafeMPC voxel)
    separate: bool = True  # the static map and the camera's points as two clouds, a barrier each (run_episode)


def setting(robot: str) -> Setting:
    if robot == "planar2":
        return Setting(robot, Scene((), 2, "empty"), np.zeros((0, 2), np.float32), Sensor(0.05), 5.0)
    static = Scene.benchmark("table_pick")
    # the controller takes the camera's 1 cm returns as they are: 2 cm voxels (SafeMPC voxel) made a
    # step 1.15x cheaper and the colliding runs' contact longer (docs/control.md)
    return Setting(robot, static, static.point_cloud(0.03), Sensor(0.01, CAMERA, 0.003, 0.3, SHADOW, SHADOW_STEP), 5.0)


def _nominal(mpc, start, goal, duration) -> np.ndarray:
    mpc.reset()
    q, out = start.copy(), []
    for _ in range(int(round(duration / DT))):
        q = q + DT * mpc.step(q, goal, None)
        out.append(q.copy())
    return np.array(out)


def episode(
    controller, checker, st: Setting, run: Run, rng, *, start=None, separate: bool | None = None, keep_trajectory=False
):
    """``run_episode`` on one drawn run of a setting: the run's start (or ``start``), goal and obstacle, the
    setting's sensor, static cell, duration and cloud separation (``separate`` overrides it), steps of ``DT``."""
    return run_episode(
        controller,
        checker,
        run.start if start is None else start,
        run.goal,
        run.obstacle,
        st.sensor,
        st.static,
        st.static_points,
        st.duration,
        DT,
        rng,
        keep_trajectory=keep_trajectory,
        separate=st.separate if separate is None else separate,
    )


def make_runs(field, checker, st: Setting, n: int, seed: int) -> list[Run]:
    rng = np.random.default_rng(seed)
    robot = field.robot
    # the draw's nominal motion, its controller pinned: a change of SafeMPC's defaults leaves the draws as they are
    mpc = SafeMPC(field, horizon=1, dt=DT, lookahead=None, deadline_s=10.0)  # no cut: the draw is the same on any load
    runs: list[Run] = []
    dim = robot.workspace_dim
    while len(runs) < n:
        q = robot.sample_configurations(64, torch.Generator().manual_seed(int(rng.integers(1 << 31)))).double().numpy()
        ok = ~np.asarray(checker.self_collision(q))
        if len(st.static):
            ok &= np.asarray(checker.min_distance(q, st.static)) > 0.05
        q = q[ok]
        if len(q) < 2 or np.linalg.norm(q[0] - q[1]) < 1.0:
            continue
        start, goal = q[0], q[1]
        nominal = _nominal(mpc, start, goal, st.duration)
        if np.linalg.norm(nominal[-1] - goal) > 0.02:
            continue
        moving_until = int(np.argmax(np.linalg.norm(nominal - goal, axis=1) < 0.05))
        if moving_until < 10:
            continue
        k = int(rng.integers(moving_until // 4, max(moving_until // 4 + 1, 3 * moving_until // 4)))
        sph = robot.spheres(torch.as_tensor(nominal[k], dtype=torch.float32)).numpy()
        outer = np.flatnonzero(robot.sphere_body.numpy() >= _outer_from(robot))
        p = sph[rng.choice(outer), :dim]
        if dim == 2:
            size, v = np.array([0.3, 0.3]), np.array([-rng.uniform(0.5, 1.0), 0.0])
        else:
            a = rng.uniform(0, 2 * np.pi)
            size, v = np.array([0.1, 0.1, 0.3]), rng.uniform(0.2, 0.5) * np.array([np.cos(a), np.sin(a), 0.0])
        t_cross = (k + 1) * DT
        travel = TRAVEL[dim] / np.linalg.norm(v)  # s from entering to the crossing point, and as long to leave
        obs = MovingObstacle(size, p - v * t_cross, v, max(0.0, t_cross - travel), t_cross + travel)
        j0 = int(round(obs.since / DT))  # where the robot is when the obstacle appears: it must come in from afar
        first = Scene((obs.at(obs.since),), dim)
        if (
            float(np.asarray(checker.min_distance((start if j0 == 0 else nominal[j0 - 1])[None], first))[0])
            < APPEAR_CLEAR[dim]
        ):
            continue
        present = [j for j in range(len(nominal)) if obs.at((j + 1) * DT) is not None]
        if _near_inner_links(robot, nominal, obs, present) < INNER_CLEAR:
            continue
        hits = [
            np.asarray(checker.scene_collision(nominal[j][None], Scene((obs.at((j + 1) * DT),), dim)))[0]
            for j in present
        ]
        if any(hits):
            runs.append(Run(start, goal, obs))
    return runs


OUTER_FROM = {"ur5": 2}  # the UR5's forearm (body 2) is an outer link: its wrist sits on it, so a box
# crossing a wrist sphere 0.15 m from the forearm was (almost) never drawn; every other robot: dof // 2


def _outer_from(robot) -> int:
    """The first body the obstacle is placed across (and the inner links' end)."""
    return OUTER_FROM.get(robot.name, robot.dof // 2)


def _near_inner_links(robot, nominal: np.ndarray, obs: MovingObstacle, present: list[int]) -> float:
    """The obstacle's closest approach (m) to the spheres of the inner links (bodies before ``_outer_from``) of
    the nominal motion: those links' short lever arms cannot move them out of its way."""
    inner = np.flatnonzero((robot.sphere_body.numpy() >= 0) & (robot.sphere_body.numpy() < max(1, _outer_from(robot))))
    sph = robot.spheres(torch.as_tensor(nominal[present], dtype=torch.float32)).numpy()[:, inner]
    best = np.inf
    for k, j in enumerate(present):
        prim = obs.at((j + 1) * DT)
        best = min(best, float(np.min(prim.sdf(sph[k, :, : sph.shape[-1] - 1]) - sph[k, :, -1])))
    return best


def sensor_generator(st: Setting, before: list, seed: int, horizon: int) -> np.random.Generator:
    """The job's sensor generator for ``horizon`` as it stands when the run after ``before`` (the runs
    that came first, ``Run`` each) begins: one generator through the runs, so a run's noise depends on
    the runs before it (``skip_episode`` draws their frames)."""
    rng = np.random.default_rng(seed + horizon)
    for r in before:
        skip_episode(r.obstacle, st.sensor, st.duration, DT, rng)
    return rng


def run_mpc_experiment(
    robot: str = "planar2",
    runs: int = 100,
    horizons=HORIZONS,
    seed: int = 0,
    out: str = "results",
    runs_long: int | None = None,
    table_from_log: bool = False,
    logs: tuple = (),
    controller: dict | None = None,
    only: tuple = (),
) -> Path:
    """Runs the table's rows (module doc) and writes ``out/mpc_<robot>.md``, logging every run to
    ``out/mpc_<robot>.jsonl`` as it ends (experiments/mpc_tables.py). ``table_from_log``: run nothing;
    write the table from ``logs`` (default: that log) as they stand: a job stopped part-way keeps every run
    it finished, and rows of separate jobs can stand in one table. ``controller``: SafeMPC keywords for the
    rows' controller (``proximal``, ``anticipation``, ``lookahead``: None for off; the runs are drawn with a
    nominal controller pinned apart from these). ``only``: run just those runs of the draw, each
    with the sensor noise it gets in the whole job (the frames of the runs before it drawn and dropped:
    ``skip_episode``), so a run of a table replays alone as it ran there (on the same machine: docs/control.md,
    "Replays across machines"). A job whose log already holds
    this same command (killed part-way) resumes: its logged runs are kept and skipped, the rest appended."""
    out = Path(out)
    if table_from_log:
        paths = list(logs) or [out / f"mpc_{robot}.jsonl"]
        return write_table(
            robot, read_logs(paths), setting(robot), DT, out / f"mpc_{robot}.md", table_command(robot, out, tuple(logs))
        )
    field = load_field(robot)
    field.warmup()
    checker = ExactChecker(field.robot)
    st = setting(robot)
    only = tuple(sorted(set(only)))
    if only and not 0 <= only[0] <= only[-1] < runs:
        raise InvalidInputError(f"--only takes runs 0 .. {runs - 1} of the draw, got {list(only)}")
    all_runs = make_runs(field, checker, st, runs, seed)
    rows = []
    # the look-ahead always written out: logs made while its default was off have no flag, and a
    # job must neither resume them nor be read as their controller
    controller = {"lookahead": LOOKAHEAD, **(controller or {})}
    command = command_line(robot, runs, seed, out, runs_long, tuple(horizons), controller, only)
    log = out / f"mpc_{robot}.jsonl"
    log.parent.mkdir(parents=True, exist_ok=True)
    logged = logged_runs(log, command)  # a killed job's finished runs, where its log is this command's
    if not logged:
        log.write_text(json.dumps(log_header(command)) + "\n")
    for H in horizons:
        mpc = SafeMPC(field, horizon=H, dt=DT, voxel=st.voxel, **controller)
        use = all_runs if runs_long is None or H <= 10 else all_runs[:runs_long]
        rng = sensor_generator(st, [], seed, H)
        eps = []
        for i, r in enumerate(tqdm(use, desc=f"mpc {robot} H={H}", unit="run")):
            kept = logged.get((H, i))
            if kept is not None or (only and i not in only):
                skip_episode(r.obstacle, st.sensor, st.duration, DT, rng)  # the noise stays the whole job's
                if kept is not None:
                    eps.append(kept)
                continue
            ep = episode(mpc, checker, st, r, rng)
            eps.append(ep)
            with log.open("a") as fh:
                fh.write(json.dumps(log_row(H, i, ep)) + "\n")
        rows.append(Row(H, eps))
    if not only:
        _figures(field, checker, st, all_runs[0], out, seed, controller=controller)
    return write_table(robot, rows, st, DT, out / f"mpc_{robot}.md", command, tau=mpc.max_distance)


def _figures(
    field, checker, st: Setting, run: Run, out: Path, seed: int, horizon: int = 10, controller: dict | None = None
) -> list[Path]:
    """The three-panel figure and the GIF of the first run at H = 10."""
    mpc = SafeMPC(field, horizon=horizon, dt=DT, voxel=st.voxel, **(controller or {}))
    ep = episode(mpc, checker, st, run, np.random.default_rng(seed), keep_trajectory=True)
    fig, gif = out / f"mpc_{st.robot}.png", out / f"mpc_{st.robot}.gif"
    run_figure(field.robot, ep, run.obstacle, DT, fig, st.static_points)
    run_gif(field.robot, ep, run.obstacle, DT, gif, st.static_points)
    return [fig, gif]


@dataclass(frozen=True)
class Replay:
    """One run of a logged job, simulated again with its trajectory kept: the job's ``command``, its
    ``setting``, the drawn ``run``, ``horizon``, ``index`` (the run's place in the draw) and the ``episode``
    (``Episode.trajectory``, ``seen``, ``active_rows``, ``phi``, ``collided`` per step)."""

    command: str
    setting: Setting
    run: Run
    horizon: int
    index: int
    episode: Episode


def logged_command(log: str | Path) -> argparse.Namespace:
    """The ``cssdf experiment mpc`` command a run log's header holds, parsed."""
    log = Path(log)
    if not log.is_file():
        raise MissingFileError(f"MPC run log {log} does not exist")
    try:
        header = json.loads(log.read_text().splitlines()[0])
        command = header["command"]
        words = shlex.split(command)
    except (IndexError, json.JSONDecodeError, KeyError, TypeError, AttributeError, ValueError) as exc:
        raise FileFormatError(
            f"{log}: not an MPC run log (its first line is the job's command: cssdf experiment mpc writes one)"
        ) from exc
    if words[:3] != ["cssdf", "experiment", "mpc"]:
        raise FileFormatError(f"{log}: its header is not a cssdf experiment mpc command: {command!r}")
    parser = argparse.ArgumentParser(prog="cssdf experiment mpc", add_help=False, exit_on_error=False)
    add_mpc_run_flags(parser)
    try:
        args, _ = parser.parse_known_args(words[3:])
    except argparse.ArgumentError as exc:
        raise FileFormatError(f"{log}: its header command does not parse: {exc}") from exc
    args.command = command
    return args


def replay_logged_run(log: str | Path, horizon: int | None = None, run: int = 0) -> Replay:
    """Run ``run`` of the logged job at ``horizon`` (default: its first), simulated again as the job ran it:
    the same draw, controller keywords and sensor noise (``only``'s rule); on another machine or load a
    deadline cut can differ (docs/control.md, "Replays across machines")."""
    args = logged_command(log)
    H = args.horizons[0] if horizon is None else int(horizon)
    if H not in args.horizons:
        raise InvalidInputError(f"{log} ran horizons {args.horizons}, not H = {H}")
    n = args.runs if args.runs_long is None or H <= 10 else args.runs_long
    if not 0 <= run < n:
        raise InvalidInputError(f"{log} ran runs 0 .. {n - 1} at H = {H}, not run {run}")
    if args.only and run not in args.only:
        raise InvalidInputError(f"{log} ran only runs {args.only} of its draw, not run {run}")
    field = load_field(args.robot)
    field.warmup(quiet=True)  # as the job: no first-query compile inside a step's deadline
    checker = ExactChecker(field.robot)
    st = setting(args.robot)
    runs = make_runs(field, checker, st, run + 1, args.seed)  # the draw is sequential: its first runs are the job's
    controller = {"lookahead": LOOKAHEAD, **controller_keywords(args)}
    mpc = SafeMPC(field, horizon=H, dt=DT, voxel=st.voxel, **controller)
    rng = sensor_generator(st, runs[:run], args.seed, H)
    ep = episode(mpc, checker, st, runs[run], rng, keep_trajectory=True)
    return Replay(args.command, st, runs[run], H, run, ep)
