"""Labelling on a local Ray instance of 2 CPUs against the single process with 2 threads, on the same
run: the Panda, 8 shards of 12 500 within-limits samples (one configuration per point, complete
strategy, exact labels: what ``cssdf build`` generates), each path in its own fresh folder. Both
wall times include everything a user waits for (Ray: starting and stopping the instance; workers
building the spatial hash and oracle)."""

from __future__ import annotations

import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from ..data.generate import MANIFEST, GenerateConfig, generate, load_shard
from ..robots.registry import load_robot
from .._tables import markdown_table


def _timed(robot, cfg: GenerateConfig, **kw) -> tuple[float, Path]:
    out = Path(tempfile.mkdtemp(prefix="cssdf_bench_ray_"))
    t0 = time.perf_counter()
    generate(robot, out, cfg, progress=False, **kw)
    return time.perf_counter() - t0, out


def _identical(a: Path, b: Path) -> bool:
    import json

    names = sorted(json.loads((a / MANIFEST).read_text())["shards"])
    return all(np.array_equal(load_shard(a / n)[k], load_shard(b / n)[k]) for n in names for k in ("x", "d", "grad"))


def run(samples: int = 100_000, shards: int = 8) -> str:
    import numba

    robot = load_robot("panda")
    cfg = GenerateConfig(samples=samples, shard_size=samples // shards, box="limits", group_size=1, seed=5)
    numba.set_num_threads(2)
    generate(
        robot, tempfile.mkdtemp(prefix="cssdf_bench_warm_"), GenerateConfig(samples=500, shard_size=500), progress=False
    )  # compile / cache load
    t_local, local = _timed(robot, cfg, workers=2)
    t_ray, ray_dir = _timed(robot, cfg, ray="auto", workers=2)
    same = _identical(local, ray_dir)
    for d in (local, ray_dir):
        shutil.rmtree(d, ignore_errors=True)
    rows = [
        ["single process, --workers 2 (numba threads)", f"{t_local:.1f}", f"{samples / t_local:.0f}", "1.00"],
        [
            "local Ray, 2 CPUs (--ray auto --workers 2)",
            f"{t_ray:.1f}",
            f"{samples / t_ray:.0f}",
            f"{t_ray / t_local:.2f}",
        ],
    ]
    table = markdown_table(["path", "wall s", "samples/s", "time ratio to single process"], rows)
    return (
        f"### Generation on Ray vs one process (Panda, {samples} samples in {shards} shards)\n\n"
        f"{__doc__}\n\n{table}\n\n"
        f"Shards bit-identical between the two paths: {'yes' if same else 'NO'}.\n"
    )
