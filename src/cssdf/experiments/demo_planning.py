"""The planning part of ``make demo``: one planar scene with the paper's three methods side by side, and
a robometrics bookshelf problem on the Panda, each verified, with their figures."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..field.pretrained import load_field
from ..geometry.checker import ExactChecker
from ..planning.figures import planar_figure, swept_spheres_figure
from ..planning.plan import plan
from ..planning.problems import PANDA_SPACING, make_problems
from ..scenes.scene import load_problems

PANDA_PROBLEM = 2  # robometrics-demo: a goal inside the bookshelf


def _line(label: str, r) -> str:
    state = "verified collision-free" if r.success else f"failed ({r.info.get('reason')})"
    return f"  {label}: {state}, {r.length:.2f} rad, {1e3 * r.planning_time_s:.0f} ms"


def run_planning_demo(out: Path) -> list[str]:
    lines = []
    field = load_field("planar2")
    p = make_problems("planar2", 1, seed=0)[0]
    scene = p.scene()
    pts = p.points(scene)
    results = {m: plan(field, p.start, p.goal, pts, scene=scene, method=m, seed=0) for m in ("sampling", "sampling+opt", "safe-opt")}
    planar_figure(field, pts, results, out / "planning_planar2.png", scene=scene)
    lines.append(f"planning, planar2 ({len(scene)} circles, {len(pts)} cloud points):")
    lines += [_line(m, r) for m, r in results.items()]
    field = load_field("panda")
    pr = load_problems("robometrics-demo")[PANDA_PROBLEM]
    d = np.asarray(ExactChecker(field.robot).min_distance(pr.goal_ik, pr.scene))
    goal = pr.goal_ik[int(np.argmax(d))]
    pts = pr.scene.point_cloud(PANDA_SPACING)
    r = plan(field, pr.start, goal, pts, scene=pr.scene, method="safe-opt", seed=0)
    swept_spheres_figure(field.robot, pts, r, out / "planning_bookshelf.png")
    lines.append(f"planning, Panda, robometrics-demo problem {PANDA_PROBLEM} ({len(pts)} cloud points, goal {1e3 * d.max():.0f} mm from the shelf):")
    lines.append(_line("safe-opt", r))
    lines.append(f"wrote {out / 'planning_planar2.png'} and {out / 'planning_bookshelf.png'}")
    return lines
