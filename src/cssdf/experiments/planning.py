"""``cssdf experiment planning --robot planar2|panda``: the paper's planning tables on saved problems.

Every planner sees the same problems (``planning/problems.py``; generated once, seeded, into
``results/planning_problems_<robot>.json``, read back afterwards). Per problem:
- **solvable**: OMPL RRTConnect under the exact checker solves it within ``SOLVABLE_S`` (5 s) -- that
  run is also the RRTConnect row of the comparison;
- on a solvable problem only (the others are recorded as skipped: no metric counts them),
  ours (``sampling``, ``sampling+opt``, ``safe-opt``) with the shipped field, ``time_limit`` for the
  sampling stage; the OMPL planners of ``COMPARED`` under the exact checker (first-solution planners
  with ``time_limit``, the anytime ones with ``ANYTIME_S``: the paper ran RRT* and InformedRRT* for 500 ms).
Metrics per the exact checker, on the returned trajectory at <= 0.01 rad: CR (share of states in
collision; for ours 0 by construction -- every success was verified -- and measured anyway), TL
(joint-space length, rad), AT (planning time, ms, verification included), success on solvable
problems. For the optimisers also the CR of their first, unverified output (``CR raw``: what the
paper's table measures for the non-safe optimiser, before our verification replaces a colliding
result by the verified sampling path).
Results go to ``results/planning_<robot>.jsonl`` as they come (a rerun resumes), the tables to
``results/planning_<robot>.md`` and the figure of the first problem to ``results/planning_<robot>.png``.
"""

from __future__ import annotations

import json
import signal
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from ..errors import InvalidInputError, MissingFileError
from ..field.pretrained import load_field
from ..geometry.checker import ExactChecker
from ..planning import ompl_planners
from ..planning.figures import planar_figure, swept_spheres_figure
from ..planning.obstacles import forget_cloud
from ..planning.planner import plan
from ..planning.problems import make_problems
from ..scenes.problem import read_problems, write_problems
from .judge import collision_rate
from .planning_baselines import BASELINE_ROWS, FAMILIES, BaselineRunner, baseline_rows, check_available
from .planning_tables import OURS, write_tables

COMPARED = ("RRT", "KPIECE1", "BKPIECE1", "LBKPIECE1", "PRM", "RRTstar", "InformedRRTstar", "BITstar", "AORRTC")
ANYTIME_S = 0.5
SOLVABLE_S = 5.0


@dataclass(frozen=True)
class PlanningExperimentConfig:
    robot: str = "planar2"
    problems: int = 100
    seed: int = 0
    time_limit: float = 5.0
    compare: tuple[str, ...] = COMPARED  # OMPL planners' names and baseline families (planning_baselines.FAMILIES)
    compare_every: int = 1  # the OMPL comparison planners on every k-th problem (the baselines on every one)
    out: str = "results"
    problem_file: str | None = None  # a problem set to read (cssdf problems make ...): outputs named by its stem

    @property
    def tag(self) -> str:
        """What the outputs are named by: the robot, or the problem file's stem."""
        return self.robot if self.problem_file is None else Path(self.problem_file).stem

    @property
    def problems_path(self) -> Path:
        if self.problem_file is not None:
            return Path(self.problem_file)
        return Path(self.out) / f"planning_problems_{self.robot}.json"


def _record(checker, problem, scene, method: str, r) -> dict:
    rec = {
        "problem": problem.name,
        "group": problem.group,
        "method": method,
        "success": bool(r.success),
        "time_ms": 1e3 * r.planning_time_s,
        "length": r.length,
        "reason": r.info.get("reason", ""),
        "repairs": len(r.info.get("repairs", [])),
        "approach": sum(r.info.get("approach", {}).values()),
        "duration_s": float(r.times[-1]) if r.success and len(r.times) else None,
    }
    rec["cr"] = collision_rate(checker, r.waypoints, scene) if r.success else None
    cands = r.info.get("candidates", [])
    rec["cr_raw"] = collision_rate(checker, cands[0], scene) if cands else rec["cr"]
    opt = r.info.get("optimisation", [])
    if opt:
        rec["opt_ms"] = 1e3 * sum(o["seconds"] for o in opt)
        rec["field_states"] = sum(o.get("field_states", 0) for o in opt)
    return rec


def run_planning_experiment(cfg: PlanningExperimentConfig) -> Path:
    out = Path(cfg.out)
    prob_path = cfg.problems_path
    if prob_path.is_file():
        problems = read_problems(prob_path)
    elif cfg.problem_file is not None:
        raise MissingFileError(f"problem file {prob_path} not found (cssdf problems make ... writes one)")
    else:
        problems = make_problems(cfg.robot, cfg.problems, cfg.seed)
        write_problems(problems, prob_path)
    problems = problems[: cfg.problems]
    others = sorted({p.robot for p in problems} - {cfg.robot})
    if others:
        robots = ", ".join(others)
        raise InvalidInputError(f"{prob_path} holds problems for robot {robots}, not '{cfg.robot}' (--robot)")
    unknown = [c for c in cfg.compare if c not in FAMILIES and c not in ompl_planners.PLANNERS]
    if unknown:
        raise InvalidInputError(
            f"--compare: unknown {', '.join(unknown)}; OMPL planners ({', '.join(sorted(ompl_planners.PLANNERS))}) "
            f"or baselines ({', '.join(FAMILIES)})"
        )
    field = load_field(cfg.robot)
    check_available(cfg.compare, field.robot)
    field.warmup()
    checker = ExactChecker(field.robot)
    baselines = BaselineRunner(field, checker, cfg.time_limit, cfg.seed)
    log = out / f"planning_{cfg.tag}.jsonl"
    done: dict[tuple[str, str], bool] = {}  # what a killed run finished: (problem, method) -> success
    if log.is_file():
        for line in log.read_text().splitlines():
            if line.strip():
                d = json.loads(line)
                done[(d["problem"], d["method"])] = bool(d["success"])
    first = problems[0]  # one untimed plan: the first call of each stage pays one-off set-up costs
    plan(
        field,
        first.start,
        first.goal,
        first.points(),
        scene=first.scene,
        method="safe-opt",
        time_limit=cfg.time_limit,
        seed=cfg.seed,
    )
    baselines.warm_up(first, baseline_rows(cfg.compare))
    signal.signal(signal.SIGINT, signal.default_int_handler)
    wrote = False
    with log.open("a") as fh:
        for k, p in enumerate(tqdm(problems, desc=f"planning {cfg.robot}", unit="problem")):
            scene = p.scene
            pts = p.points()
            methods = ["ompl:RRTConnect@solvable", *OURS]
            methods += list(baseline_rows(cfg.compare))  # the baselines on every problem
            if k % cfg.compare_every == 0:
                methods += [f"ompl:{n}" for n in cfg.compare if n not in FAMILIES]
            solvable = done.get((p.name, methods[0]))
            for m in methods:
                if (p.name, m) in done:
                    continue
                if solvable is False:
                    fh.write(
                        json.dumps(
                            {
                                "problem": p.name,
                                "group": p.group,
                                "method": m,
                                "success": False,
                                "skipped": "unsolvable",
                                "time_ms": None,
                                "length": None,
                                "cr": None,
                                "cr_raw": None,
                            }
                        )
                        + "\n"
                    )
                    continue
                if m in BASELINE_ROWS:
                    rec = {"problem": p.name, "group": p.group, "method": m} | baselines.run(m, p)
                    fh.write(json.dumps(rec) + "\n")
                    fh.flush()
                    wrote = True
                    continue
                forget_cloud()  # every plan's AT includes its cloud's structure
                if m.endswith("@solvable"):
                    r = plan(
                        field,
                        p.start,
                        p.goal,
                        pts,
                        scene=scene,
                        method="ompl:RRTConnect",
                        time_limit=SOLVABLE_S,
                        seed=cfg.seed,
                    )
                else:
                    tl = ANYTIME_S if m.startswith("ompl:") and m[5:] in ompl_planners.ANYTIME else cfg.time_limit
                    r = plan(field, p.start, p.goal, pts, scene=scene, method=m, time_limit=tl, seed=cfg.seed)
                if m.endswith("@solvable"):
                    solvable = bool(r.success)
                fh.write(json.dumps(_record(checker, p, scene, m, r)) + "\n")
                fh.flush()
                wrote = True
    if wrote or not (out / f"planning_{cfg.tag}.png").is_file():  # a rerun that finds all done redoes nothing
        _figure(field, problems[0], out, cfg)
    return write_tables(cfg.robot, log, out, cfg)


def _figure(field, problem, out: Path, cfg: PlanningExperimentConfig) -> Path:
    """The paper's figure on the first problem: planar2, the three methods over the C-space field and in
    the workspace; Panda, the safe-opt trajectory's swept spheres over the scene."""
    scene = problem.scene
    pts = problem.points()
    path = out / f"planning_{cfg.tag}.png"
    if field.robot.workspace_dim == 2:
        res = {
            m: plan(
                field, problem.start, problem.goal, pts, scene=scene, method=m, time_limit=cfg.time_limit, seed=cfg.seed
            )
            for m in OURS
        }
        planar_figure(field, pts, res, path, scene=scene)
    else:
        r = plan(
            field,
            problem.start,
            problem.goal,
            pts,
            scene=scene,
            method="safe-opt",
            time_limit=cfg.time_limit,
            seed=cfg.seed,
        )
        swept_spheres_figure(field.robot, pts, r, path)
    return path
