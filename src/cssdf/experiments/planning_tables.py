"""The tables of ``cssdf experiment planning`` from its JSONL log (experiments/planning.py)."""

from __future__ import annotations

import json
import platform
from dataclasses import asdict
from pathlib import Path

import numpy as np

from .._io import atomic_write_text
from .planning_baselines import GRID_RESOLUTION, BaselineOptions

SOLVABLE = "ompl:RRTConnect@solvable"
OURS = ("sampling", "sampling+opt", "safe-opt")
# the paper's numbers beside ours: (CR %, TL rad, AT ms) per method
PAPER_PLANAR = {
    "sampling": (0.0, 8.359, 1.702),
    "sampling+opt": (6.100, 5.793, 3.216),
    "safe-opt": (0.0, 5.928, 130.48),
}
PAPER_7DOF = {
    "sampling": (0.274, 34.279, 8.846),
    "sampling+opt": (15.066, 17.898, 31.738),
    "safe-opt": (0.561, 18.054, 171.117),
}
PAPER_COMPARISON = {
    "RRTConnect": (0.274, 34.279, 8.846),
    "BiEST": (0.256, 51.036, 7.715),
    "LazyPRM": (0.258, 8.903, 422.712),
    "KPIECE1": (0.558, 89.549, 42.256),
    "CHOMP": (0.236, 31.492, 641.569),
    "STOMP": (0.312, 26.792, 796.784),
    "TrajOpt": (0.296, 23.594, 191.232),
    "RRTstar": (0.342, 5.858, 501.234),
    "EST": (0.997, 29.488, 8.1041),
    "PDST": (1.278, 18.677, 40.621),
    "InformedRRTstar": (0.242, 5.754, 501.454),
    "RRT": (1.233, 19.510, 7.903),
    "ours (safe-opt)": (0.561, 16.758, 161.117),
}
NOT_IN_WHEEL = ("BiEST", "EST", "LazyPRM", "PDST")
BASELINE_LABELS = {  # our row -> the paper's row it stands for
    "chomp": "CHOMP",
    "chomp@sampling": "CHOMP",
    "stomp": "STOMP",
    "stomp@sampling": "STOMP",
    "drake-kto": "TrajOpt",
}


def _load(log: Path) -> list[dict]:
    return [json.loads(x) for x in log.read_text().splitlines() if x.strip()]


def _fmt(x, nd=3) -> str:
    return "-" if x is None or (isinstance(x, float) and not np.isfinite(x)) else f"{x:.{nd}f}"


def _stats(rows: list[dict], problems: set[str]) -> dict:
    rows = [r for r in rows if r["problem"] in problems]
    ok = [r for r in rows if r["success"]]
    crs = [r["cr"] for r in ok if r["cr"] is not None]
    raw = [r["cr_raw"] for r in rows if r.get("cr_raw") is not None]
    t = [r["time_ms"] for r in ok]
    return {
        "n": len(rows),
        "success": len(ok),
        "cr": 100 * np.mean(crs) if crs else None,
        "any": sum(c > 0 for c in crs),
        "cr_raw": 100 * np.mean(raw) if raw else None,
        "raw_any": sum(c > 0 for c in raw),
        "tl_med": float(np.median([r["length"] for r in ok])) if ok else None,
        "tl_mean": float(np.mean([r["length"] for r in ok])) if ok else None,
        "at_mean": float(np.mean(t)) if t else None,
        "at_med": float(np.median(t)) if t else None,
    }


def _paired_length(by: dict, a: str, b: str) -> tuple[float | None, int]:
    """Median over problems both solved of TL(a) / TL(b)."""
    la = {r["problem"]: r["length"] for r in by.get(a, []) if r["success"]}
    lb = {r["problem"]: r["length"] for r in by.get(b, []) if r["success"]}
    common = sorted(set(la) & set(lb))
    if not common:
        return None, 0
    return float(np.median([la[p] / max(lb[p], 1e-9) for p in common])), len(common)


def write_tables(robot: str, log: Path, out: Path, cfg) -> Path:
    rows = _load(log)
    by: dict[str, list[dict]] = {}
    for r in rows:
        by.setdefault(r["method"], []).append(r)
    problems = sorted({r["problem"] for r in rows})
    solvable = {r["problem"] for r in by.get(SOLVABLE, []) if r["success"]}
    feasible = solvable & {r["problem"] for r in by.get("sampling", []) if r["success"]}
    approach = {r["problem"] for m in OURS for r in by.get(m, []) if r.get("approach")}
    paper = PAPER_PLANAR if robot == "planar2" else PAPER_7DOF
    L = [
        f"# Planning: {robot}",
        "",
        f"Command: `cssdf experiment planning --robot {robot} --problems {cfg.problems} --time-limit {cfg.time_limit}`"
        + (f" `--compare-every {cfg.compare_every}`" if cfg.compare_every != 1 else "")
        + (f" `--problem-file {cfg.problem_file}`" if getattr(cfg, "problem_file", None) else "")
        + f"; {platform.processor() or platform.machine()}, 2 cores. "
        f"Problems: `{getattr(cfg, 'problem_file', None) or f'{out.name}/planning_problems_{robot}.json'}` "
        "(planning/problems.py says how they were drawn).",
        "",
        f"- problems: {len(problems)}; solvable (OMPL RRTConnect + exact checker within 5 s): {len(solvable)}",
        "- solvable but not solved by our sampling stage (the sphere model at its clearance; counted apart): "
        f"{len(solvable - feasible)}",
        "- problems whose start or goal the search's sphere model refused while the mesh checker calls it free "
        f"(planned to a nearby state that keeps the clearance, joined by a motion shown free): {len(approach)}",
        "",
        "## Ours (paper Table planar / 7-DoF planning)",
        "",
        "CR: share of trajectory states (<= 0.01 rad) in collision by the exact checker, over successes; "
        "'any': successes with any colliding state; 'CR raw': the optimiser's first output before verification "
        "(what the paper measures). Success over solvable problems, and over those our sampling stage solved "
        "(sphere-feasible).",
        "",
        "| method | CR % | any | CR raw % (any) | TL median (mean) rad | AT mean / median ms "
        "| success / solvable | success / sphere-feasible | paper CR % / TL / AT ms |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for m in OURS:
        s = _stats(by.get(m, []), solvable)
        f = _stats(by.get(m, []), feasible)
        pc = paper[m]
        L.append(
            f"| {m} | {_fmt(s['cr'])} | {s['any']} | {_fmt(s['cr_raw'])} ({s['raw_any']}) "
            f"| {_fmt(s['tl_med'], 2)} ({_fmt(s['tl_mean'], 2)}) | "
            f"{_fmt(s['at_mean'], 1)} / {_fmt(s['at_med'], 1)} "
            f"| {s['success']} / {len(solvable)} ({_pct(s['success'], len(solvable))}) | "
            f"{f['success']} / {len(feasible)} ({_pct(f['success'], len(feasible))}) | {pc[0]} / {pc[1]} / {pc[2]} |"
        )
    if robot == "panda":
        L += [
            "",
            "## Comparison (paper Table 7-DoF comparison)",
            "",
            f"OMPL planners under the exact checker (motion checks at 0.01 rad, or the sphere certificate), "
            f"simplified by OMPL's "
            f"simplifier; first-solution planners with {cfg.time_limit} s, "
            f"anytime ones (RRTstar, InformedRRTstar, BITstar, AORRTC, PRM) "
            f"with 0.5 s. Over solvable problems each planner was run on.",
            "",
            "| planner | CR % | TL median rad | AT mean / median ms | success | paper CR % / TL / AT ms |",
            "|---|---|---|---|---|---|",
        ]
        names = (
            [("RRTConnect", SOLVABLE)]
            + [(m[5:], m) for m in sorted(by) if m.startswith("ompl:") and m != SOLVABLE]
            + [(f"{BASELINE_LABELS[m]} ({m})", m) for m in BASELINE_LABELS if m in by]
            + [("ours (safe-opt)", "safe-opt")]
        )
        for label, m in names:
            ran = {r["problem"] for r in by.get(m, [])} & solvable
            s = _stats(by.get(m, []), ran)
            pc = PAPER_COMPARISON.get(BASELINE_LABELS.get(m, label))
            L.append(
                f"| {label} | {_fmt(s['cr'])} | {_fmt(s['tl_med'], 2)} "
                f"| {_fmt(s['at_mean'], 1)} / {_fmt(s['at_med'], 1)} | "
                f"{s['success']} / {len(ran)} | {'-' if pc is None else f'{pc[0]} / {pc[1]} / {pc[2]}'} |"
            )
        for label in NOT_IN_WHEEL:
            pc = PAPER_COMPARISON[label]
            L.append(f"| {label} | not in the ompl 2.0.1 wheel | | | | {pc[0]} / {pc[1]} / {pc[2]} |")
        for label in sorted(set(BASELINE_LABELS.values()) - {BASELINE_LABELS[m] for m in by if m in BASELINE_LABELS}):
            pc = PAPER_COMPARISON[label]
            L.append(f"| {label} | not run (paper's numbers only) | | | | {pc[0]} / {pc[1]} / {pc[2]} |")
    L += _baseline_section(robot, by, solvable, BaselineOptions.of(cfg.time_limit, getattr(cfg, "seed", 0)))
    L += ["", "## Length against OMPL (median over problems both solved of TL ours / TL theirs)", ""]
    for m in OURS:
        for other in (SOLVABLE, "ompl:InformedRRTstar"):
            ratio, n = _paired_length(by, m, other)
            if n:
                L.append(f"- {m} / {other.replace('@solvable', '')}: {_fmt(ratio, 2)} over {n} problems")
    groups = sorted({r["group"] for r in rows})
    if len(groups) > 1:
        L += [
            "",
            "## Per scene (solvable problems): success, TL median rad, AT median ms",
            "",
            "| scene | solvable | " + " | ".join(("RRTConnect",) + OURS) + " |",
            "|---|---|" + "---|" * (len(OURS) + 1),
        ]
        for g in groups:
            gp = {r["problem"] for r in rows if r["group"] == g} & solvable
            cells = []
            for m in (SOLVABLE,) + OURS:
                s = _stats(by.get(m, []), gp)
                cells.append(f"{s['success']} / {_fmt(s['tl_med'], 2)} / {_fmt(s['at_med'], 0)}")
            L.append(f"| {g} | {len(gp)} | " + " | ".join(cells) + " |")
    path = out / f"planning_{getattr(cfg, 'tag', robot)}.md"
    atomic_write_text(path, "\n".join(L) + "\n")
    return path


def _baseline_section(robot: str, by: dict, solvable: set[str], options: BaselineOptions) -> list[str]:
    """The optimisation baselines beside ours: success, collision-free, CR, TL, duration, AT, the paper's
    numbers, the paired ratios and the parameters they ran with."""
    rows = [m for m in BASELINE_LABELS if m in by]
    if not rows:
        return []
    L = [
        "",
        "## Optimisation baselines: CHOMP, STOMP, a TrajOpt-class optimiser"
        + (" (paper Table 7-DoF comparison)" if robot != "planar2" else ""),
        "",
        "CHOMP and STOMP: ours, written from their papers (planning/baselines/), on the sphere model against a "
        f"signed distance grid of the scene's primitives ({GRID_RESOLUTION[2 if robot == 'planar2' else 3]} m); "
        "TrajOpt-class: Drake 1.51.1's KinematicTrajectoryOptimization with minimum-distance constraints "
        "(SNOPT) on the sphere model and the scene's primitives. '@sampling': started from our verified "
        "sampling path (its AT included). Success as each reports it; collision-free: successes with no "
        "state in collision by the exact checker at 0.01 rad; CR over successes. The grid / Drake plant is "
        "built once per scene, outside AT (as roboplan's scene). Over the solvable problems each ran on.",
        "",
        "| method | success | collision-free | CR % | any | TL median rad | duration median s "
        "| AT median / mean ms | paper CR % / TL / AT ms |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for m in ("sampling", "safe-opt", *rows):
        ran = {r["problem"] for r in by.get(m, [])} & solvable
        rs = [r for r in by.get(m, []) if r["problem"] in ran]
        s = _stats(rs, ran)
        ok = [r for r in rs if r["success"]]
        clean = sum(r["cr"] == 0 for r in ok)
        dur = [r["duration_s"] for r in ok if r.get("duration_s") is not None]
        pc = PAPER_COMPARISON.get(BASELINE_LABELS.get(m, "ours (safe-opt)" if m == "safe-opt" else "RRTConnect"))
        paper = "-" if m == "sampling" or pc is None or robot == "planar2" else f"{pc[0]} / {pc[1]} / {pc[2]}"
        L.append(
            f"| {m} | {s['success']} / {len(ran)} | {clean} / {len(ran)} | {_fmt(s['cr'])} | {s['any']} | "
            f"{_fmt(s['tl_med'], 2)} | {_fmt(float(np.median(dur)) if dur else None, 2)} | "
            f"{_fmt(s['at_med'], 1)} / {_fmt(s['at_mean'], 1)} | {paper} |"
        )
    L += ["", "Medians over the solvable problems both solve, collision-free (safe-opt / baseline):", ""]
    mine = {r["problem"]: r for r in by.get("safe-opt", []) if r["success"] and r["cr"] == 0}
    for m in rows:
        theirs = {r["problem"]: r for r in by[m] if r["success"] and r["cr"] == 0 and r["problem"] in solvable}
        both = sorted(set(mine) & set(theirs))
        if not both:
            continue

        def ratio(k: str) -> str:
            v = [mine[p][k] / max(theirs[p][k], 1e-9) for p in both if mine[p].get(k) and theirs[p].get(k)]
            return f"{np.median(v):.2f}" if v else "-"

        L.append(
            f"- {m} ({len(both)} problems): AT {ratio('time_ms')}, TL {ratio('length')}, duration {ratio('duration_s')}"
        )
    L += [
        "",
        "Parameters (planning/baselines/, experiments/drake_peer.py; docs/baselines.md says why):",
        "",
        f"- CHOMP: `{_params(asdict(options.chomp))}`",
        f"- STOMP: `{_params(asdict(options.stomp))}`",
    ]
    if "drake-kto" in rows:
        L.append(f"- Drake KTO: `{_params(asdict(options.drake))}`")
    return L


def _params(d: dict, prefix: str = "") -> str:
    items = []
    for k, v in d.items():
        if isinstance(v, dict):
            items.append(_params(v, f"{k}."))
        else:
            items.append(f"{prefix}{k}={v}")
    return ", ".join(items)


def _pct(a: int, b: int) -> str:
    return f"{100 * a / b:.1f} %" if b else "-"
