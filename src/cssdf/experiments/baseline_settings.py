"""``cssdf experiment baseline-settings``: the parameter check that chose CHOMP's and STOMP's defaults.

Every ``EVERY``-th problem of ``results/planning_problems_panda.json`` (21 of the 205), each setting of
``CHOMP_SETTINGS`` / ``STOMP_SETTINGS`` from the straight line, the scene's signed grid as the planning
experiment builds it (``planning_baselines.BaselineRunner``). Per setting: success, collision-free by the
exact checker, AT median, TL median. Rows go to ``results/baseline_settings_panda.jsonl`` as they come (a
rerun resumes), the table to ``results/baseline_settings_panda.md``.
"""

from __future__ import annotations

import argparse
import json
import signal
from dataclasses import replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

from .._io import atomic_write_text
from ..field.pretrained import load_field
from ..geometry.checker import ExactChecker
from ..planning.baselines import CHOMPOptions, CostWeights, STOMPOptions, chomp, stomp
from ..scenes.problem import read_problems
from .judge import collision_rate
from .planning_baselines import BaselineRunner
from .planning_peers import logged_pairs, run_resumable

EVERY = 10
CHOMP_SETTINGS = {  # learning rate, smoothness weight, obstacle margin (m)
    "lr 2, lambda 0.05, eps 0.05": CHOMPOptions(learning_rate=2.0, smoothness_weight=0.05, costs=CostWeights(0.05)),
    "lr 5, lambda 0.05, eps 0.05": CHOMPOptions(learning_rate=5.0, smoothness_weight=0.05, costs=CostWeights(0.05)),
    "lr 2, lambda 0.05, eps 0.1": CHOMPOptions(learning_rate=2.0, smoothness_weight=0.05, costs=CostWeights(0.1)),
    "lr 2, lambda 0.01, eps 0.05": CHOMPOptions(learning_rate=2.0, smoothness_weight=0.01, costs=CostWeights(0.05)),
    "lr 2, lambda 0.01, eps 0.1": CHOMPOptions(learning_rate=2.0, smoothness_weight=0.01, costs=CostWeights(0.1)),
    "lr 5, lambda 0.01, eps 0.1": CHOMPOptions(learning_rate=5.0, smoothness_weight=0.01, costs=CostWeights(0.1)),
    "lr 5, lambda 0.002, eps 0.1": CHOMPOptions(learning_rate=5.0, smoothness_weight=0.002, costs=CostWeights(0.1)),
    "lr 5, lambda 0.01, eps 0.2": CHOMPOptions(learning_rate=5.0, smoothness_weight=0.01, costs=CostWeights(0.2)),
}
STOMP_SETTINGS = {  # noise (rad), its decay, sensitivity h, obstacle margin (m)
    "noise 0.3, decay 0.99, h 10, eps 0.05": STOMPOptions(noise=0.3, noise_decay=0.99),
    "noise 0.5, decay 0.99, h 10, eps 0.05": STOMPOptions(noise=0.5, noise_decay=0.99),
    "noise 0.2, decay 1, h 10, eps 0.05": STOMPOptions(noise=0.2, noise_decay=1.0),
    "noise 0.3, decay 0.99, h 20, eps 0.05": STOMPOptions(noise=0.3, noise_decay=0.99, sensitivity=20.0),
    "noise 0.3, decay 0.99, h 10, eps 0.1": STOMPOptions(noise=0.3, noise_decay=0.99, costs=CostWeights(0.1)),
}


def run(out: Path, time_limit: float = 5.0) -> Path:
    problems = read_problems(out / "planning_problems_panda.json")[::EVERY]
    field = load_field("panda")
    checker = ExactChecker(field.robot)
    margin = max(o.costs.epsilon for o in (*CHOMP_SETTINGS.values(), *STOMP_SETTINGS.values()))
    runner = BaselineRunner(field, checker, time_limit, seed=0, margin=margin)
    log = out / "baseline_settings_panda.jsonl"
    done = logged_pairs(log)
    runner.warm_up(problems[0], ("chomp", "stomp"))
    todo = [(f"chomp: {k}", o) for k, o in CHOMP_SETTINGS.items()] + [
        (f"stomp: {k}", o) for k, o in STOMP_SETTINGS.items()
    ]
    signal.signal(signal.SIGINT, signal.default_int_handler)
    with log.open("a") as fh:
        for p in tqdm(problems, desc="baseline settings", unit="problem"):
            grid = runner.grid(p)
            for name, o in todo:
                if (p.name, name) in done:
                    continue
                solve = chomp if name.startswith("chomp") else stomp
                r = solve(field.robot, p.start, p.goal, grid, replace(o, time_limit_s=time_limit))
                rec = {"problem": p.name, "method": name, "success": bool(r.success)}
                rec |= {"time_ms": 1e3 * r.planning_time_s, "length": r.length}
                rec["cr"] = collision_rate(checker, r.waypoints, p.scene) if r.success else None
                fh.write(json.dumps(rec) + "\n")
                fh.flush()
    return write_table(log, out / "baseline_settings_panda.md", len(problems))


def write_table(log: Path, path: Path, n: int) -> Path:
    rows = [json.loads(x) for x in log.read_text().splitlines() if x.strip()]
    lines = [
        "# CHOMP and STOMP settings (Panda)",
        "",
        f"`cssdf experiment baseline-settings`: every {EVERY}th problem of `results/planning_problems_panda.json` "
        f"({n} problems), from the straight line, the scene's signed grid; one run, 2 cores.",
        "",
        "| setting | success | collision-free | AT median ms | TL median rad |",
        "|---|---|---|---|---|",
    ]
    for name in dict.fromkeys(r["method"] for r in rows):
        rs = [r for r in rows if r["method"] == name]
        ok = [r for r in rs if r["success"]]
        clean = sum(r["cr"] == 0 for r in ok)
        at = f"{np.median([r['time_ms'] for r in ok]):.0f}" if ok else "-"
        tl = f"{np.median([r['length'] for r in ok]):.2f}" if ok else "-"
        lines.append(f"| {name} | {len(ok)} / {len(rs)} | {clean} / {len(rs)} | {at} | {tl} |")
    atomic_write_text(path, "\n".join(lines) + "\n")
    return path


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(
        prog="python -m cssdf.experiments.baseline_settings", description=__doc__.split("\n\n")[0]
    )
    ap.add_argument("--out", default="results")
    ap.add_argument("--time-limit", type=float, default=5.0)
    a = ap.parse_args(argv)
    run_resumable(lambda: run(Path(a.out), a.time_limit))


if __name__ == "__main__":
    main()
