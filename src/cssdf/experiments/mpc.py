"""``cssdf experiment mpc --robot planar2|panda``: the safe MPC among a moving obstacle (paper Table
"MPC online control"), for H in {1, 10, 50, 100}.

Runs (seeded, ``make_runs``):
- ``planar2``: the paper's 0.3 m square moving leftward (-x) at 0.5-1 m/s across the arm's nominal motion
  from a start to a goal, no static obstacle; the cloud is its outline at 5 cm.
- ``panda``: a forearm-sized box (0.1 x 0.1 x 0.3 m) moving horizontally at 0.2-0.5 m/s in a random
  direction across the nominal motion, inside the shared ``table_pick`` scene (its cloud at 3 cm); the
  box is seen as a depth camera behind the robot at (-0.6, 0, 1.3) m would (near faces only, 1 cm spacing,
  3 mm noise, up to 30 % of points missing per frame, so the count changes every frame), refreshed every
  step (100 Hz); the cloud counts the 10 cm behind every return as occupied (``fill_shadow``: two layers
  5 cm apart, thinned to 2 cm voxels; the space the seen faces hide). A camera behind the robot sees the
  faces the arm meets first; from the front (1.5, 0, 1.2) the arm met the unseen back faces in 26 of 100
  runs at H = 1 with an earlier controller (filling 15 cm behind every seen point at 1 cm did not cure
  it and made the cloud 15 times larger); with the shipped one, the first 20 runs at H = 1 seen from
  the front had no collision with the fill or without it (docs/control.md, Occlusion). The controller gets the static scene's
  cloud (the cell's map) and the camera's points as two clouds (``Setting.separate``), so the table and
  the box each have a barrier (control/barrier.py).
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

import json
import platform
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from .._io import atomic_write_text
from ..control.mpc import GAMMA, SafeMPC
from ..control.simulate import Episode, MovingObstacle, Sensor, run_episode
from ..scenes.scene import Scene

HORIZONS = (1, 10, 50, 100)
PAPER = {1: (0.62, 3.000, 280.275), 10: (3.44, 2.001, 204.230), 50: (3.21, 2.001, 56.425), 100: (4.83, 2.001, 39.098)}
DT = 0.01
TRAVEL = {2: 1.5, 3: 0.5}  # m the obstacle travels to the crossing point and beyond it before it leaves
APPEAR_CLEAR = {2: 0.5, 3: 0.2}  # m between the robot and the obstacle when it appears
INNER_CLEAR = 0.15  # m: the obstacle's path keeps this far from the inner links of the nominal motion
CAMERA = np.array([-0.6, 0.0, 1.3])
# m: the space behind the camera's returns counted as occupied (scenes/shadow.py), the box's smaller side,
# in layers SHADOW_STEP apart thinned to SHADOW_SPACING voxels: without it the arm met a face the camera
# never saw; unthinned the step cost 1.37x more (docs/control.md, Occlusion)
SHADOW, SHADOW_STEP, SHADOW_SPACING = 0.10, 0.05, 0.02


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
    return Setting(robot, static, static.point_cloud(0.03), Sensor(0.01, CAMERA, 0.003, 0.3, SHADOW, SHADOW_STEP, SHADOW_SPACING), 5.0)


def _nominal(mpc, start, goal, duration) -> np.ndarray:
    mpc.reset()
    q, out = start.copy(), []
    for _ in range(int(round(duration / DT))):
        q = q + DT * mpc.step(q, goal, None)
        out.append(q.copy())
    return np.array(out)


def make_runs(field, checker, st: Setting, n: int, seed: int) -> list[Run]:
    rng = np.random.default_rng(seed)
    robot = field.robot
    mpc = SafeMPC(field, horizon=1, dt=DT)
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
        outer = np.flatnonzero(robot.sphere_body.numpy() >= robot.dof // 2)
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
        if float(np.asarray(checker.min_distance((start if j0 == 0 else nominal[j0 - 1])[None], first))[0]) < APPEAR_CLEAR[dim]:
            continue
        present = [j for j in range(len(nominal)) if obs.at((j + 1) * DT) is not None]
        if _near_inner_links(robot, nominal, obs, present) < INNER_CLEAR:
            continue
        hits = [np.asarray(checker.scene_collision(nominal[j][None], Scene((obs.at((j + 1) * DT),), dim)))[0] for j in present]
        if any(hits):
            runs.append(Run(start, goal, obs))
    return runs


def _near_inner_links(robot, nominal: np.ndarray, obs: MovingObstacle, present: list[int]) -> float:
    """The obstacle's closest approach (m) to the spheres of the inner links (bodies before dof // 2) of
    the nominal motion: those links' short lever arms cannot move them out of its way."""
    inner = np.flatnonzero((robot.sphere_body.numpy() >= 0) & (robot.sphere_body.numpy() < max(1, robot.dof // 2)))
    sph = robot.spheres(torch.as_tensor(nominal[present], dtype=torch.float32)).numpy()[:, inner]
    best = np.inf
    for k, j in enumerate(present):
        prim = obs.at((j + 1) * DT)
        best = min(best, float(np.min(prim.sdf(sph[k, :, : sph.shape[-1] - 1]) - sph[k, :, -1])))
    return best


def run_mpc_experiment(robot: str = "planar2", runs: int = 100, horizons=HORIZONS, seed: int = 0, out: str = "results",
                       runs_long: int | None = None, table_from_log: bool = False) -> Path:
    """Runs the table's rows (module doc) and writes ``out/mpc_<robot>.md``, logging every run to
    ``out/mpc_<robot>.jsonl`` as it ends. ``table_from_log``: run nothing; write the table from that log
    as it stands (a job stopped part-way keeps every run it finished: its last row then counts fewer runs)."""
    if table_from_log:
        return _table_from_log(robot, Path(out), runs, seed, runs_long)
    import cssdf

    field = cssdf.load_field(robot)
    field.warmup()
    checker = cssdf.ExactChecker(field.robot)
    st = setting(robot)
    all_runs = make_runs(field, checker, st, runs, seed)
    rows = []
    log = Path(out) / f"mpc_{robot}.jsonl"
    log.parent.mkdir(parents=True, exist_ok=True)
    log.write_text("")
    for H in horizons:
        mpc = SafeMPC(field, horizon=H, dt=DT, voxel=st.voxel)
        use = all_runs if runs_long is None or H <= 10 else all_runs[:runs_long]
        rng = np.random.default_rng(seed + H)
        eps = []
        for r in tqdm(use, desc=f"mpc {robot} H={H}", unit="run"):
            ep = run_episode(mpc, checker, r.start, r.goal, r.obstacle, st.sensor, st.static, st.static_points, st.duration, DT, rng,
                             separate=st.separate)
            eps.append(ep)
            with log.open("a") as fh:
                fh.write(json.dumps(_log_row(H, len(eps) - 1, ep)) + "\n")
        rows.append((H, eps))
    _figures(field, checker, st, all_runs[0], Path(out), seed)
    return _write_table(robot, rows, st, Path(out), runs, seed, runs_long, tau=mpc.max_distance, horizons=tuple(horizons))


def _log_row(H: int, run: int, ep: Episode) -> dict:
    """One run as the log keeps it (``_episode_from_log`` reads it back; the step time as its mean)."""
    return {"H": H, "run": run, "steps": ep.steps, "collided": ep.collided_steps, "mci": ep.max_speed,
            "loop_ms": 1e3 * float(np.mean(ep.loop_s)), "reached_at": ep.reached_at, "fallbacks": ep.fallbacks}


def _episode_from_log(r: dict) -> Episode:
    """``_log_row``'s twin: an Episode with what the table needs (every step at the mean step time, so the
    step-weighted mean over runs is the same)."""
    return Episode(steps=int(r["steps"]), collided_steps=int(r["collided"]), max_speed=float(r["mci"]),
                   loop_s=[1e-3 * float(r["loop_ms"])] * int(r["steps"]), reached_at=r["reached_at"], fallbacks=int(r["fallbacks"]))


def _table_from_log(robot: str, out: Path, runs: int, seed: int, runs_long: int | None) -> Path:
    from ..control.mpc import TRUNCATION_ABOVE
    from ..errors import FileFormatError

    log = out / f"mpc_{robot}.jsonl"
    try:
        rows = [json.loads(line) for line in log.read_text().splitlines() if line.strip()]
        by_h: dict[int, list[Episode]] = {}
        for r in rows:
            by_h.setdefault(int(r["H"]), []).append(_episode_from_log(r))
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise FileFormatError(f"{log}: not a cssdf MPC experiment log ({exc!r})") from exc
    if not by_h:
        raise FileFormatError(f"{log}: no runs logged")
    counts = ", ".join(f"H = {H}: {len(e)}" for H, e in by_h.items())
    footer = f"Written from the log `{log.name}` (`--table-from-log`), runs per row as logged ({counts})."
    return _write_table(robot, list(by_h.items()), setting(robot), out, runs, seed, runs_long, tau=GAMMA + TRUNCATION_ABOVE,
                        horizons=tuple(by_h), footer=footer)


def _figures(field, checker, st: Setting, run: Run, out: Path, seed: int, horizon: int = 10) -> list[Path]:
    """The three-panel figure and the GIF of the first run at H = 10."""
    from ..control.figures import run_figure, run_gif

    mpc = SafeMPC(field, horizon=horizon, dt=DT, voxel=st.voxel)
    ep = run_episode(mpc, checker, run.start, run.goal, run.obstacle, st.sensor, st.static, st.static_points, st.duration, DT,
                     np.random.default_rng(seed), keep_trajectory=True, separate=st.separate)
    fig, gif = out / f"mpc_{st.robot}.png", out / f"mpc_{st.robot}.gif"
    run_figure(field.robot, ep, run.obstacle, DT, fig, st.static_points)
    run_gif(field.robot, ep, run.obstacle, DT, gif, st.static_points)
    return [fig, gif]


def _write_table(robot, rows, st: Setting, out: Path, runs: int, seed: int, runs_long: int | None = None, tau: float = float("nan"),
                 horizons: tuple = HORIZONS, footer: str = "") -> Path:
    n_static = len(st.static_points)
    L = [f"# Safe MPC among a moving obstacle: {robot}", "",
         f"Command: `cssdf experiment mpc --robot {robot} --runs {runs}" + (f" --runs-long {runs_long}" if runs_long else "")
         + (" --horizons " + " ".join(map(str, horizons)) if tuple(horizons) != HORIZONS else "")
         + f" --seed {seed}" + (f" --out {out}" if str(out) != "results" else "") + f"`; {platform.machine()}, 2 cores, dt = {DT} s, "
         f"gamma {GAMMA} rad, cloud refreshed every step ({n_static} static points + the obstacle's"
         + ("; the two as separate clouds, a barrier each" if st.separate and n_static else "")
         + (f", voxel-downsampled by the controller to {st.voxel} m" if st.voxel else "")
         + (f", the camera's returns filled {st.sensor.shadow} m deep behind (layers {st.sensor.layer_step} m apart"
            + (f", {st.sensor.shadow_spacing} m voxels" if st.sensor.shadow_spacing else "") + ")" if st.sensor.fills_shadow else "")
         + f"; truncation max_distance {tau:.3f} rad). Runs drawn as experiments/mpc.py says.", "",
         "| H | runs | CR % (steps) | runs with a collision | MCI rad/s | CF Hz (mean step ms) | goal reached | time to goal s (median) | fallbacks | paper CR % / MCI / CF Hz |",
         "|---|---|---|---|---|---|---|---|---|---|"]
    for H, eps in rows:
        steps = sum(e.steps for e in eps)
        coll = sum(e.collided_steps for e in eps)
        loop = float(np.mean(np.concatenate([e.loop_s for e in eps])))
        reached = [e.reached_at for e in eps if e.reached_at is not None]
        pc = PAPER[H]
        L.append(f"| {H} | {len(eps)} | {100 * coll / max(steps, 1):.3f} | {sum(e.any_collision for e in eps)} | {max(e.max_speed for e in eps):.3f} | "
                 f"{1 / loop:.0f} ({1e3 * loop:.2f}) | {len(reached)} / {len(eps)} ({100 * len(reached) / len(eps):.0f} %) | "
                 f"{np.median(reached) if reached else float('nan'):.2f} | {sum(e.fallbacks for e in eps)} | {pc[0]} / {pc[1]} / {pc[2]} |")
    if footer:
        L += ["", footer]
    path = out / f"mpc_{robot}.md"
    atomic_write_text(path, "\n".join(L) + "\n")
    return path
