"""The planning and control part of ``make demo``: one planar scene with the paper's three methods side by
side, a robometrics bookshelf problem on the Panda, each verified, and the planar dynamic scene under
the safe MPC, with their figures and GIF."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..control.figures import run_figure, run_gif
from ..control.mpc import SafeMPC
from ..field.pretrained import load_field
from ..geometry.checker import ExactChecker
from ..planning.figures import planar_figure, swept_spheres_figure
from ..planning.planner import plan
from ..planning.problems import PANDA_SPACING, make_problems
from ..planning.result import PlanResult
from ..scenes.problem import load_problems
from ..scenes.scene import Scene
from .mpc import DT, Replay, episode, make_runs, setting

PANDA_PROBLEM = 2  # robometrics-demo: a goal inside the bookshelf


def _line(label: str, r) -> str:
    state = "verified collision-free" if r.success else f"failed ({r.info.get('reason')})"
    return f"  {label}: {state}, {r.length:.2f} rad, {1e3 * r.planning_time_s:.0f} ms"


@dataclass(frozen=True)
class PlanningDemo:
    """What the demo printed (``lines``) and ran: the Panda's plan (``field``, ``scene``, ``cloud``,
    ``plan``, ``problem``: its robometrics-demo index) and the planar MPC run (``mpc``), for recordings."""

    lines: list
    field: object
    scene: Scene
    cloud: np.ndarray
    plan: PlanResult
    problem: int
    mpc: Replay


def run_planning_demo(out: Path) -> PlanningDemo:
    lines = []
    field = load_field("planar2")
    p = make_problems("planar2", 1, seed=0)[0]
    scene = p.scene
    pts = p.points()
    results = {
        m: plan(field, p.start, p.goal, pts, scene=scene, method=m, seed=0)
        for m in ("sampling", "sampling+opt", "safe-opt")
    }
    planar_figure(field, pts, results, out / "planning_planar2.png", scene=scene)
    lines.append(f"planning, planar2 ({len(scene)} circles, {len(pts)} cloud points):")
    lines += [_line(m, r) for m, r in results.items()]
    field = load_field("panda")
    pr = load_problems("robometrics-demo")[PANDA_PROBLEM]
    d = np.asarray(ExactChecker(field.robot).min_distance(pr.goals, pr.scene))
    goal = pr.goals[int(np.argmax(d))]
    pts = pr.scene.point_cloud(PANDA_SPACING)
    r = plan(field, pr.start, goal, pts, scene=pr.scene, method="safe-opt", seed=0)
    swept_spheres_figure(field.robot, pts, r, out / "planning_bookshelf.png")
    lines.append(
        f"planning, Panda, robometrics-demo problem {PANDA_PROBLEM} "
        f"({len(pts)} cloud points, goal {1e3 * d.max():.0f} mm from the shelf):"
    )
    lines.append(_line("safe-opt", r))
    lines.append(f"wrote {out / 'planning_planar2.png'} and {out / 'planning_bookshelf.png'}")
    mpc_lines, replay = _mpc_demo(out)
    return PlanningDemo(lines + mpc_lines, field, pr.scene, pts, r, PANDA_PROBLEM, replay)


def _mpc_demo(out: Path) -> tuple[list[str], Replay]:
    """The planar dynamic scene: the paper's 0.3 m square crossing the arm's motion, H = 10."""
    field = load_field("planar2")
    checker = ExactChecker(field.robot)
    st = setting("planar2")
    run = make_runs(field, checker, st, 1, seed=0)[0]
    mpc = SafeMPC(field, horizon=10, dt=DT)
    ep = episode(mpc, checker, st, run, np.random.default_rng(0), separate=False, keep_trajectory=True)
    run_figure(field.robot, ep, run.obstacle, DT, out / "mpc_planar2.png")
    run_gif(field.robot, ep, run.obstacle, DT, out / "mpc_planar2.gif")
    reached = f"goal reached at {ep.reached_at:.2f} s" if ep.reached_at is not None else "goal not reached"
    lines = [
        f"safe MPC, planar2, H = 10, a 0.3 m square at {abs(run.obstacle.velocity[0]):.1f} m/s across the motion: "
        f"{ep.collided_steps} of {ep.steps} steps in collision (exact checker), {reached}, "
        f"{1 / np.mean(ep.loop_s):.0f} Hz",
        f"wrote {out / 'mpc_planar2.png'} and {out / 'mpc_planar2.gif'}",
    ]
    return lines, Replay("cssdf demo", st, run, 10, 0, ep)
