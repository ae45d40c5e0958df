"""Data generation for the Panda: exact labels beside the paper's labels, spatial hash, strategies."""

from __future__ import annotations

import resource
import shutil
import tempfile
import time

from ..data.generate import GenerateConfig, generate
from ..groundtruth.spatial_hash import SpatialHash
from ..robots.registry import load_robot
from .._tables import markdown_table

PAPER = {"uniform": (0.0, 86.9), "balanced": (0.0117, 50.8505), "complete": (35.5656, 51.7351)}


def _run(robot, samples: int, **kw) -> tuple[dict, float]:
    out = tempfile.mkdtemp(prefix="cssdf_bench_")
    try:
        t0 = time.perf_counter()
        doc = generate(robot, out, GenerateConfig(samples=samples, shard_size=samples, **kw), progress=False)
        return doc, time.perf_counter() - t0
    finally:
        shutil.rmtree(out, ignore_errors=True)


def run(samples: int = 10_000) -> str:
    robot = load_robot("panda")
    h = SpatialHash.build(robot, 50_000, 0.1)
    _run(robot, 200)  # compile the kernels outside the timings
    rows = []
    for labels in ("exact", "paper"):
        doc, wall = _run(robot, samples, labels=labels)
        rate = doc["last_run"]["samples_per_s"]
        rows.append([labels, samples, wall, rate, 1e6 / rate / 60, 100 * doc["bsr"], 100 * doc["class_ratio"]])
    table = markdown_table(
        [
            "labels",
            "samples",
            "wall (s, incl. hash)",
            "samples/s",
            "1e6 samples (min, extrapolated)",
            "BSR (%)",
            "colliding (%)",
        ],
        rows,
    )
    strat = []
    for s in ("uniform", "balanced", "complete"):
        doc, _ = _run(robot, samples, strategy=s)
        strat.append([s, 100 * doc["bsr"], PAPER[s][0], 100 * doc["class_ratio"], PAPER[s][1]])
    st = markdown_table(
        ["strategy", "BSR ours (%)", "BSR paper (%)", "class ratio ours (% colliding)", "class ratio paper (%)"], strat
    )
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20
    exact_rate = rows[0][3]
    verdict = "met" if exact_rate >= 1e6 / 600 else "NOT met"
    return (
        f"### Panda dataset generation (complete strategy, {samples} samples per run, 2 cores)\n\n{table}\n\n"
        f"Target: 1e6 exact-labelled samples in <= 10 min (>= 1667 samples/s): {verdict} ({exact_rate:.0f} samples/s). "
        f"Peak memory of this benchmark process: {peak:.2f} GiB (target < 8 GiB).\n\n"
        f"{h.summary()}.\n\n### Data strategies (exact labels, {samples} samples), "
        f"beside the paper's ablation\n\n{st}\n\n"
        "Class ratio: share of colliding samples (self-collision, outside the joint limits, "
        "or the point inside a sphere).\n"
    )
