"""``cssdf experiment mbm-planning``: ours and roboplan on MotionBenchMaker's own Panda problems, planned
against the sensor cloud, judged against the true scene.

Problems (``results/mbm_problems_<scene>.json``, made once by ``cssdf problems make motionbenchmaker``'s
code, planning/mbm_problems.py, then read back): per shipped scene, ``--problems`` draws of its variation
with the goal a query pose solved by ``cssdf.ik`` (up to 4 distinct solutions, nearest the start first)
and the start ``robots_panda.yaml``'s state (or a start query's solution). The cloud every planner gets is
the scene as the sensor file's depth cameras see it, one return per 1 cm voxel (scenes/sensors.py,
scenes/motion_bench_maker.py ``CLOUD_VOXEL``). Per
problem:

- ``sampling`` and ``safe-opt`` (ours): ``cssdf.plan(field, start, goals, cloud)``, the goal set in its
  order, verified against the cloud (no scene given: the planner never sees the true primitives);
- ``roboplan:octree``: roboplan RRTConnect + shortcut + TOPP-RA on an octree of the same cloud (2 cm
  voxels), the goals tried in the same order (each with the time limit; none begun after it);
- ``roboplan:primitives``: the same given the true scene's primitives (what no sensor gives: the peer's
  upper bound).
Every output is judged by the exact checker against the true scene at 0.01 rad (CR; collision-free: no
state in collision). AT: planning time (ms), ours with the cloud's structure and verification, roboplan
without its scene / octree build (``build_ms``). Rows go to ``results/planning_mbm.jsonl`` as they come (a
rerun resumes; Ctrl-C keeps them), the tables to ``results/planning_mbm.md``.
"""

from __future__ import annotations

import argparse
import json
import signal
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from .._io import atomic_write_text
from ..errors import EndpointError
from ..field.pretrained import load_field
from ..planning.mbm_problems import make_mbm_problems
from ..planning.obstacles import exact_checker, forget_cloud
from ..planning.planner import plan
from ..scenes.benchmarks import scene_names
from ..scenes.problem import read_problems, write_problems
from .judge import collision_rate
from .planning_peers import _length, logged_pairs, run_resumable, summary_rows
from .roboplan_peer import RoboplanOptions, RoboplanPeer

METHODS = ("sampling", "safe-opt", "roboplan:octree", "roboplan:primitives")
OCTREE = 0.02  # m: the sensors' resolution


def problems_for(field, scene: str, n: int, seed: int, out: Path) -> list:
    path = out / f"mbm_problems_{scene}.json"
    if path.is_file():
        got = read_problems(path)
        if len(got) >= n:
            return got[:n]
    bar = tqdm(total=n, desc=f"problems {scene}", unit="problem")
    problems = make_mbm_problems(field, scene, n, seed, progress=lambda i, k: bar.update(k - bar.n))
    bar.close()
    write_problems(problems, path)
    return problems


def _peer_plan(peer, p, time_limit: float, seed: int):
    """roboplan to the goal set in order -> (result, goal index, seconds). Its planner's limit is fixed when
    it is built, so each goal gets ``time_limit`` and no goal is begun after ``time_limit`` has passed."""
    t0 = time.perf_counter()
    r = None
    for k, g in enumerate(p.goals):
        if time.perf_counter() - t0 >= time_limit:
            break
        r = peer.plan(p.start, g, seed=seed)
        if r.success:
            return r, k, time.perf_counter() - t0
    return r, -1, time.perf_counter() - t0


def run(scenes: list[str], n: int, seed: int, time_limit: float, out: Path) -> Path:
    field = load_field("panda")
    field.warmup(quiet=True)
    checker = exact_checker(field.robot)
    log = out / "planning_mbm.jsonl"
    done = logged_pairs(log)
    all_problems = [(s, problems_for(field, s, n, seed, out)) for s in scenes]
    first = all_problems[0][1][0]  # one untimed plan of each kind: one-off set-up costs
    plan(field, first.start, first.goals, first.points(), method="safe-opt", seed=seed)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    with log.open("a") as fh:
        for scene, problems in all_problems:
            for p in tqdm(problems, desc=f"planning {scene}", unit="problem"):
                todo = [m for m in METHODS if (p.name, m) not in done]
                if not todo:
                    continue
                pts = p.points()
                for m in todo:
                    rec = {"problem": p.name, "group": scene, "method": m, "cloud_points": len(pts)}
                    if m.startswith("roboplan:"):
                        obstacles = pts if m.endswith("octree") else p.scene
                        peer = RoboplanPeer.panda(
                            obstacles, RoboplanOptions(time_limit_s=time_limit, octree_resolution=OCTREE)
                        )
                        r, k, dt = _peer_plan(peer, p, time_limit, seed)
                        rec |= {"success": bool(r is not None and r.success), "time_ms": 1e3 * dt, "goal": k}
                        rec["build_ms"] = 1e3 * peer.build_time_s
                        if rec["success"]:
                            traj = r.trajectory_q if len(r.trajectory_q) else r.path
                            rec |= {
                                "duration_s": float(r.duration_s),
                                "length": _length(r.path),
                                "cr": max(
                                    collision_rate(checker, r.path, p.scene), collision_rate(checker, traj, p.scene)
                                ),
                            }
                        else:
                            rec["reason"] = r.reason if r is not None else "no time left"
                    else:
                        forget_cloud()  # every plan's AT includes its cloud's structure
                        try:
                            r = plan(field, p.start, p.goals, pts, method=m, time_limit=time_limit, seed=seed)
                        except EndpointError as e:
                            rec |= {"success": False, "time_ms": None, "reason": str(e)}
                        else:
                            rec |= {"success": bool(r.success), "time_ms": 1e3 * r.planning_time_s}
                            rec |= {"goal": r.info.get("goal_index", -1), "reason": r.info.get("reason", "")}
                            rec["approach"] = sum(r.info.get("approach", {}).values())
                            if r.success:
                                rec |= {
                                    "duration_s": float(r.times[-1]),
                                    "length": _length(r.waypoints),
                                    "cr": collision_rate(checker, r.waypoints, p.scene),
                                }
                    fh.write(json.dumps(rec) + "\n")
                    fh.flush()
    return write_table(log, out / "planning_mbm.md", n, seed, time_limit)


def write_table(log: Path, path: Path, n: int, seed: int, time_limit: float) -> Path:
    rows = [json.loads(x) for x in log.read_text().splitlines() if x.strip()]
    groups = sorted({r["group"] for r in rows})
    pts = [r["cloud_points"] for r in rows if r["method"] == METHODS[0]]
    lines = [
        "# MotionBenchMaker's problems, planned against its sensor clouds (Panda, one run, 2 cores)",
        "",
        f"`cssdf experiment mbm-planning --problems {n} --seed {seed} --time-limit {time_limit}` "
        "(experiments/mbm_planning.py). Problems: per scene, draws of MotionBenchMaker's variation, the goal "
        "its query pose solved by `cssdf.ik` (up to 4 solutions, planned to in order), the start its robot "
        "state (planning/mbm_problems.py; files `results/mbm_problems_<scene>.json`). Cloud: the sensor "
        f"file's depth cameras, one return per 1 cm voxel (median {np.median(pts) if pts else 0:.0f} points). "
        "Ours and roboplan:octree see only the cloud; roboplan:primitives gets the true primitives. Judge: "
        "the exact checker against the true scene at 0.01 rad.",
        "",
        "| scene | method | success | collision-free | AT median ms | AT mean ms | duration median s "
        "| TL median rad | CR % |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    lines += summary_rows(rows, groups, METHODS)
    atomic_write_text(path, "\n".join(lines) + "\n")
    return path


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(prog="python -m cssdf.experiments.mbm_planning", description=__doc__.split("\n\n")[0])
    shipped = ", ".join(scene_names())
    ap.add_argument("--scenes", nargs="*", default=None, help=f"default: every shipped one ({shipped})")
    ap.add_argument("--problems", type=int, default=100, help="problems per scene")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--time-limit", type=float, default=5.0)
    ap.add_argument("--out", default="results")
    a = ap.parse_args(argv)
    run_resumable(lambda: run(a.scenes or scene_names(), a.problems, a.seed, a.time_limit, Path(a.out)))


if __name__ == "__main__":
    main()
