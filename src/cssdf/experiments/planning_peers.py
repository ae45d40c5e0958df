"""``cssdf experiment planning-peers``: our planners beside roboplan 0.7.0 on the same Panda problems, in
one run, every output judged by our exact checker.

Problems: ``results/planning_problems_panda.json`` (planning/problems.py says how they were drawn: the
seven MotionBenchMaker scenes with seeded start / goal pairs, goals 5-30 mm from an obstacle by the mesh
checker, the straight line between them colliding, and the five robometrics problems). Per problem:

- ``sampling`` and ``safe-opt`` (ours: ``cssdf.plan`` with the scene's cloud at the problem's spacing,
  verified against the scene's primitives; AT includes the cloud's proximity structure and the
  verification);
- ``roboplan:primitives``: roboplan RRTConnect + shortcut + TOPP-RA given the scene's primitives;
- ``roboplan:octree``: the same given an octree of the cloud ours gets (voxels of the cloud's spacing).

roboplan's scene (and octree) is built once per scene, outside its AT (its ``build_time_s``); ours builds
its structure inside every plan. Metrics: success; AT (ms); duration (s) of the timed output; TL (rad)
of the path; CR: share of the output's states (densified to 0.01 rad) the exact checker finds in
collision with the scene or itself. Rows go to ``results/planning_peers_panda.jsonl`` as they come (a
rerun resumes) and the tables to ``results/planning_peers_panda.md``.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ..field.pretrained import load_field
from ..geometry.checker import ExactChecker
from ..errors import EndpointError
from ..planning.obstacles import forget_cloud
from ..planning.planner import plan
from ..scenes.problem import read_problems
from .judge import collision_rate
from .roboplan_peer import RoboplanOptions, RoboplanPeer

METHODS = ("sampling", "safe-opt", "roboplan:primitives", "roboplan:octree")


def _length(w: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(w, axis=0), axis=1).sum())


def run(problems_path: Path, out: Path, time_limit: float, seed: int, limit: int | None) -> Path:
    problems = [p for p in read_problems(problems_path) if p.robot == "panda"][:limit]
    field = load_field("panda")
    field.warmup(quiet=True)
    checker = ExactChecker(field.robot)
    log = out / "planning_peers_panda.jsonl"
    done = logged_pairs(log)
    first = problems[0]  # one untimed plan of each kind: one-off set-up costs (kernels, imports)
    sc0 = first.scene
    plan(field, first.start, first.goal, first.points(), scene=sc0, method="safe-opt", seed=seed)
    RoboplanPeer.panda(sc0, RoboplanOptions(time_limit_s=time_limit)).plan(first.start, first.goal, seed=seed)
    peers: dict = {}
    signal.signal(signal.SIGINT, signal.default_int_handler)
    with log.open("a") as fh:
        for p in tqdm(problems, desc="planning peers", unit="problem"):
            scene = p.scene
            pts = p.points()
            key = json.dumps(p.source, sort_keys=True)
            for m in METHODS:
                if (p.name, m) in done:
                    continue
                rec = {"problem": p.name, "group": p.group, "method": m}
                if m.startswith("roboplan:"):
                    kind = m.split(":")[1]
                    if (key, kind) not in peers:
                        obstacles = scene if kind == "primitives" else pts
                        opts = RoboplanOptions(time_limit_s=time_limit, octree_resolution=p.spacing)
                        peers = {k: v for k, v in peers.items() if k[0] == key}  # one scene's peers at a time
                        peers[(key, kind)] = RoboplanPeer.panda(obstacles, opts)
                    r = peers[(key, kind)].plan(p.start, p.goal, seed=seed)
                    rec |= {"success": bool(r.success), "time_ms": 1e3 * r.planning_time_s, "reason": r.reason}
                    if r.success:
                        traj = r.trajectory_q if len(r.trajectory_q) else r.path
                        rec |= {
                            "duration_s": float(r.duration_s),
                            "length": _length(r.path),
                            "cr": max(collision_rate(checker, r.path, scene), collision_rate(checker, traj, scene)),
                            "build_ms": 1e3 * r.build_time_s,
                        }
                else:
                    forget_cloud()  # every plan's AT includes its cloud's structure
                    try:
                        r = plan(field, p.start, p.goal, pts, scene=scene, method=m, time_limit=time_limit, seed=seed)
                    except EndpointError as e:  # the problems' ends are free by the exact checker: never expected
                        fh.write(json.dumps(rec | {"success": False, "time_ms": None, "reason": str(e)}) + "\n")
                        continue
                    rec |= {"success": bool(r.success), "time_ms": 1e3 * r.planning_time_s}
                    rec["reason"] = r.info.get("reason", "")
                    if r.success:
                        rec |= {
                            "duration_s": float(r.times[-1]),
                            "length": _length(r.waypoints),
                            "cr": collision_rate(checker, r.waypoints, scene),
                            "sampling_ms": 1e3 * r.info["sampling"]["seconds"],
                            "verification_ms": 1e3 * r.info["verification"]["seconds"],
                        }
                fh.write(json.dumps(rec) + "\n")
                fh.flush()
    return write_table(log, out / "planning_peers_panda.md", time_limit)


def write_table(log: Path, path: Path, time_limit: float) -> Path:
    rows = [json.loads(x) for x in log.read_text().splitlines() if x.strip()]
    groups = sorted({r["group"] for r in rows})
    lines = [
        "# Planning beside roboplan 0.7.0 (Panda, one run, 2 cores)",
        "",
        f"`cssdf experiment planning-peers --time-limit {time_limit}`; problems: "
        "`results/planning_problems_panda.json` (planning/problems.py: seven MotionBenchMaker scenes, seeded "
        "start / goal pairs with goals 5-30 mm from an obstacle, the straight line colliding; five robometrics "
        "problems). Ours get the scene's 3 cm cloud and are verified against its primitives; roboplan gets the "
        "primitives or an octree of the same cloud (3 cm voxels). CR: exact checker, 0.01 rad, on every output; "
        "collision-free: the successes with no state in collision by it.",
        "",
        "| scene | method | success | collision-free | AT median ms | AT mean ms | duration median s | TL median rad "
        "| CR % |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    lines += summary_rows(rows, groups, METHODS)
    # ratios on the problems both solve
    by = {}
    for r in rows:
        if r["success"]:
            by.setdefault(r["problem"], {})[r["method"]] = r
    lines += ["", "Medians over the problems both solve (ours / peer):", ""]
    for ours in ("sampling", "safe-opt"):
        for peer in ("roboplan:primitives", "roboplan:octree"):
            both = [v for v in by.values() if ours in v and peer in v]
            if not both:
                continue
            at = np.median([v[ours]["time_ms"] / v[peer]["time_ms"] for v in both])
            du = np.median([v[ours]["duration_s"] / v[peer]["duration_s"] for v in both])
            tl = np.median([v[ours]["length"] / v[peer]["length"] for v in both])
            lines.append(f"- {ours} / {peer} ({len(both)} problems): AT {at:.2f}, duration {du:.2f}, TL {tl:.2f}")
    path.write_text("\n".join(lines) + "\n")
    return path


def summary_rows(rows: list[dict], groups: list[str], methods) -> list[str]:
    """Per group (and "all") and method: success, collision-free, AT median / mean, duration, TL, CR -- the
    rows of a peers table (``| scene | method | ... | CR % |``) from its log's records."""
    out = []
    for g in [*groups, "all"]:
        for m in methods:
            rs = [r for r in rows if r["method"] == m and (g == "all" or r["group"] == g)]
            if not rs:
                continue
            ok = [r for r in rs if r["success"]]
            t = [r["time_ms"] for r in ok]
            clean = sum(r["cr"] == 0 for r in ok)
            out.append(
                f"| {g} | {m} | {len(ok)} / {len(rs)} | {clean} / {len(rs)} | {_med(t)} | {_mean(t)} | "
                f"{_med([r['duration_s'] for r in ok], 2)} | {_med([r['length'] for r in ok], 2)} | "
                f"{100 * np.mean([r['cr'] for r in ok]) if ok else float('nan'):.3f} |"
            )
    return out


def _med(v, digits: int = 1) -> str:
    return f"{np.median(v):.{digits}f}" if len(v) else "-"


def _mean(v, digits: int = 1) -> str:
    return f"{np.mean(v):.{digits}f}" if len(v) else "-"


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(
        prog="python -m cssdf.experiments.planning_peers", description=__doc__.split("\n\n")[0]
    )
    ap.add_argument("--problems", default="results/planning_problems_panda.json")
    ap.add_argument("--out", default="results")
    ap.add_argument("--time-limit", type=float, default=5.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--limit", type=int, default=None, help="only the first N problems")
    a = ap.parse_args(argv)
    run_resumable(lambda: run(Path(a.problems), Path(a.out), a.time_limit, a.seed, a.limit))


def logged_pairs(log: Path) -> set:
    """The ``(problem, method)`` rows a resumable log already holds (none without a log)."""
    if not log.is_file():
        return set()
    rows = map(json.loads, filter(str.strip, log.read_text().splitlines()))
    return {(d["problem"], d["method"]) for d in rows}


def run_resumable(call) -> None:
    """Runs an experiment that logs its rows as they come: prints the file it wrote, or on Ctrl-C one line
    saying the rows are kept and exits 130."""
    try:
        path = call()
    except KeyboardInterrupt:
        print("interrupted: the rows so far are in the log; the same command resumes", file=sys.stderr)
        raise SystemExit(130)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
