"""``cssdf experiment ik``: ``cssdf.ik`` beside roboplan's ``SimpleIk`` on reachable poses near obstacles.

Poses: per shipped MotionBenchMaker scene (``Scene.benchmark``), ``--poses`` configurations drawn uniform
in the joint limits (seed ``--seed`` + the scene's index), kept when the exact checker calls them free of
the scene and of self-collision and within ``NEAR`` (5 cm) of an obstacle; the target is each one's tool
frame pose (``panda_hand_tcp``), so every pose is reachable without collision.

- ours: ``cssdf.ik(field, pose, cloud, scene=scene)`` (defaults: 64 seeds, margin 0.01 rad, 1 mm /
  0.01 rad), the scene's surface cloud at ``SPACING`` as the obstacles, the scene's primitives judging;
- ours at ``margin=0`` (no field: the sphere model decides, the exact checker where it refuses);
- roboplan 0.7.0 ``SimpleIk`` (C++: damped pseudo-inverse steps, 64 attempts = the home start + 63 random
  restarts, collision-checked by coal on the scene's primitives), the same tolerances.
Both judged alike: our forward kinematics at the tolerances, the exact checker (scene, self, limits).
Then the five robometrics problems planned from their goal poses, ours beside roboplan (``robometrics_rows``).
Rows go to ``results/ik_panda.md``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch

from .._io import atomic_write_text
from ..field.pretrained import load_field
from ..planning.ik.solver import ik
from ..planning.obstacles import exact_checker, forget_cloud
from ..planning.planner import plan
from ..planning.validity import ExactValidity
from ..scenes.benchmarks import scene_names
from ..scenes.problem import load_problems
from ..scenes.scene import Scene
from .judge import collision_rate
from .roboplan_peer import RoboplanOptions, RoboplanPeer

NEAR = 0.05  # m
SPACING = 0.02  # m
TOL = (1e-3, 1e-2)


def draw_poses(robot, checker, scene: Scene, n: int, seed: int) -> np.ndarray:
    """``(n, dof)`` configurations free of ``scene`` and of self-collision, within ``NEAR`` of it."""
    g = torch.Generator().manual_seed(seed)
    out: list = []
    while len(out) < n:
        q = robot.sample_configurations(256, g).double().numpy()
        d = np.asarray(checker.min_distance(q, scene))
        ok = (d > 0) & (d < NEAR) & ~np.asarray(checker.self_collision(q))
        out += list(q[ok])
    return np.array(out[:n])


def _judge(robot, exact: ExactValidity, q, T: np.ndarray) -> bool:
    if q is None:
        return False
    got = robot.frame_pose(q)
    angle = np.arccos(np.clip((np.trace(got[:3, :3].T @ T[:3, :3]) - 1) / 2, -1, 1))
    at = np.linalg.norm(got[:3, 3] - T[:3, 3]) <= TOL[0] + 1e-9 and angle <= TOL[1] + 1e-9
    return bool(at and exact.states(np.asarray(q)[None])[0])


def run(n: int, seed: int, out: Path) -> Path:
    field = load_field("panda")
    field.warmup(quiet=True)
    robot = field.robot
    checker = exact_checker(robot)
    rows = []
    for k, name in enumerate(scene_names()):
        scene = Scene.benchmark(name)
        cloud = scene.point_cloud(SPACING)
        qs = draw_poses(robot, checker, scene, n, seed + k)
        exact = ExactValidity(checker, scene)
        peer = RoboplanPeer.panda(scene, RoboplanOptions())
        home = robot.home.double().numpy()
        ik(field, robot.frame_pose(qs[0]), cloud, scene=scene)  # untimed: one-off set-up
        ours_t, ours_ok, ours_margin, peer_t, peer_ok, zero_t, zero_ok = [], 0, 0, [], 0, [], 0
        for i, q in enumerate(qs):
            T = robot.frame_pose(q)
            t = time.perf_counter()
            r = ik(field, T, cloud, scene=scene, seed=i)
            ours_t.append(time.perf_counter() - t)
            good = r.success and _judge(robot, exact, r.best, T)
            ours_ok += good
            ours_margin += bool(good and r.meets_margin[0])
            t = time.perf_counter()
            r0 = ik(field, T, cloud, scene=scene, seed=i, margin=0.0)
            zero_t.append(time.perf_counter() - t)
            zero_ok += r0.success and _judge(robot, exact, r0.best, T)
            qp, dt = peer.ik(T, robot.tool_frame, home, TOL, seed=i, restarts=63)
            peer_t.append(dt)
            peer_ok += _judge(robot, exact, qp, T)
        rows.append((name, len(qs), ours_ok, ours_margin, ours_t, zero_ok, zero_t, peer_ok, peer_t))
        print(f"{name}: ours {ours_ok}/{len(qs)} ({1e3 * np.median(ours_t):.2f} ms), roboplan {peer_ok}/{len(qs)}")
    return write_table(rows, robometrics_rows(field, seed), out / "ik_panda.md", n, seed)


def robometrics_rows(field, seed: int) -> list[str]:
    """The five robometrics problems planned from their goal poses (``panda_hand``): ours ``cssdf.plan`` to the
    pose (IK inside AT), roboplan ``SimpleIk`` then RRTConnect + shortcut + TOPP-RA on the primitives."""
    checker = exact_checker(field.robot)
    out = []
    for k, p in enumerate(load_problems("robometrics-demo")):
        pose, frame = p.pose_goal()
        cloud = p.scene.point_cloud(0.03)
        for m in ("sampling", "safe-opt"):
            forget_cloud()
            r = plan(field, p.start, pose, cloud, scene=p.scene, method=m, goal_frame=frame, seed=seed)
            out.append(_plan_row(k, m, r.success, 1e3 * r.planning_time_s, r.waypoints, r.times[-1], p, checker))
        peer = RoboplanPeer.panda(p.scene, RoboplanOptions())
        t = time.perf_counter()
        qg, _ = peer.ik(pose.matrix, frame, p.start, TOL, seed=seed, restarts=63)
        r = peer.plan(p.start, qg, seed=seed) if qg is not None else None
        ok = r is not None and r.success
        w = r.trajectory_q if ok else np.stack([p.start])
        ms = 1e3 * (time.perf_counter() - t)
        out.append(_plan_row(k, "roboplan", ok, ms, w, r.duration_s if ok else 0, p, checker))
    return out


def _plan_row(k, method, ok, ms, w, duration, p, checker) -> str:
    if not ok:
        return f"| robometrics/{k} | {method} | no | {ms:.0f} | - | - | - | - |"
    reached = np.abs(p.goals - w[-1]).max(1).min()
    cr = collision_rate(checker, w, p.scene)
    return (
        f"| robometrics/{k} | {method} | yes | {ms:.0f} | {duration:.2f} | "
        f"{np.linalg.norm(np.diff(w, axis=0), axis=1).sum():.2f} | {reached:.2f} | {100 * cr:.3f} |"
    )


def write_table(rows, robometrics: list[str], path: Path, n: int, seed: int) -> Path:
    lines = [
        "# Collision-aware IK beside roboplan's SimpleIk (Panda, one run, 2 cores)",
        "",
        f"`cssdf experiment ik --poses {n} --seed {seed}`. Poses: the tool frame of configurations free by the "
        f"exact checker within {100 * NEAR:.0f} cm of each shipped scene (experiments/ik_table.py); tolerances "
        f"{TOL[0] * 1e3:.0f} mm, {TOL[1]} rad. Ours: 64 seeds, margin 0.01 rad on the field, the scene's "
        f"{100 * SPACING:.0f} cm cloud, exact check on the primitives. roboplan: SimpleIk, 64 attempts, coal "
        "on the primitives. Margin 0: no field, the sphere model decides. Solved: at tolerance and free by our "
        "exact checker. ms: wall time a call.",
        "",
        "| scene | poses | ours solved | at margin | median ms | p90 ms | ours, margin 0: solved | median ms | "
        "p90 ms | roboplan solved | median ms | p90 ms |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    cols = [[] for _ in range(8)]
    for row in rows:
        lines.append(_row(*row))
        for c, v in zip(cols, row[1:]):
            c.append(v)
    lines.append(_row("all", *[sum(c) if not isinstance(c[0], list) else sum(c, []) for c in cols]))
    lines += [
        "",
        "The robometrics-demo problems planned from their goal poses (`panda_hand`, the problem set's own "
        "pose; 3 cm cloud, verified against the primitives). Ours: `cssdf.plan` to the pose (IK in AT). "
        "roboplan: SimpleIk (64 attempts) then RRTConnect + shortcut + TOPP-RA on the primitives (IK in AT). "
        "Goal offset: largest joint difference (rad) from the nearest of the set's own IK goals. CR: exact checker.",
        "",
        "| problem | method | solved | AT ms | duration s | TL rad | goal offset rad | CR % |",
        "|---|---|---|---|---|---|---|---|",
        *robometrics,
    ]
    atomic_write_text(path, "\n".join(lines) + "\n")
    return path


def _row(name, m, ok, margin, t, zok, zt, pok, pt) -> str:
    def pct(k):
        return f"{k} ({100 * k / m:.1f} %)"

    def ms(v):
        return f"{1e3 * np.median(v):.2f} | {1e3 * np.percentile(v, 90):.2f}"

    return f"| {name} | {m} | {pct(ok)} | {margin} | {ms(t)} | {pct(zok)} | {ms(zt)} | {pct(pok)} | {ms(pt)} |"


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(prog="python -m cssdf.experiments.ik_table", description=__doc__.split("\n\n")[0])
    ap.add_argument("--poses", type=int, default=100, help="poses per scene")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="results")
    a = ap.parse_args(argv)
    print(f"wrote {run(a.poses, a.seed, Path(a.out))}")


if __name__ == "__main__":
    main()
