"""Paper Table "System inference performance for the 7-DoF manipulator", ours beside a naive baseline.

One configuration per query (a fresh one each repetition), points drawn from the MotionBenchMaker
small-bookshelf point cloud (5 mm spacing, in the robot's frame). Rows: our query engine with
certified culling (the default engine, and the torch reference engine), the same engine evaluating
every point, and the naive baseline — the same network
in plain eager PyTorch with autograd over all points followed by eq. 4 — all measured in this run.
Median of repeated runs, in ms. The trajectory case is 64 configurations x 1e3 points in one call.
"""

from __future__ import annotations

import statistics
import time

import numpy as np
import torch

from .._tables import markdown_table
from ..field.pretrained import load_field
from ..field.rules.escape import Escape
from ..scenes.scene import Scene
from .timing import machine_line, median_time

SIZES = (1, 10, 100, 1_000, 10_000, 100_000)
PAPER = {
    "Dis (CPU)": (0.302, 0.367, 0.633, 2.431, 28.721, 286.053),
    "Dis+Grad (CPU)": (0.704, 0.866, 1.576, 5.846, 58.785, 578.978),
    "Dis (GPU)": (1.185, 1.102, 1.107, 1.174, 2.118, 22.193),
    "Dis+Grad (GPU)": (2.676, 2.551, 2.549, 2.739, 4.302, 43.233),
}


def naive_query(model, q: torch.Tensor, points: torch.Tensor, grad: bool):
    """Plain eager torch: the network on every (q, p) pair, eq. 4, autograd for the gradient."""
    B, N = q.shape[0], points.shape[0]
    with torch.enable_grad() if grad else torch.no_grad():
        qq = q.detach().clone().requires_grad_(grad)
        d = model(
            qq[:, None].expand(B, N, -1).reshape(B * N, -1), points[None].expand(B, N, -1).reshape(B * N, -1)
        ).reshape(B, N)
        all_neg = (d < 0).all(1)
        out = torch.where(all_neg, d.max(1).values, d.min(1).values)
        if grad:
            (g,) = torch.autograd.grad(out.sum(), qq)
            return out.detach(), g
    return out, None


def _median_ms(fn, configs: torch.Tensor, repeats: int) -> float:
    fn(configs[:1])  # warm-up
    times = []
    for k in range(repeats):
        q = configs[k % len(configs)][None]
        t0 = time.perf_counter()
        fn(q)
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


def cloud(spacing: float = 0.005) -> np.ndarray:
    """The small-bookshelf scene's surface points (the MotionBenchMaker scene shipped in the package)."""
    return Scene.benchmark("bookshelf_small").point_cloud(spacing)


def _colliding_case(field, torch_field, pts_all: torch.Tensor, rng: torch.Generator) -> list[list]:
    """64 configurations that collide with a 1e3-point cloud, with the escape estimate and without it."""
    pts = pts_all[torch.randperm(len(pts_all), generator=rng)[:1000]]
    q = field.robot.sample_configurations(4000, generator=rng)
    q = q[field.query(q, pts, grad=False).distance < 0][:64]
    rows = []
    shipped = field.escape
    for label, esc in (
        (f"{len(q)} colliding configurations x 1e3 points, Dis+Grad", shipped),
        ("  the same, escape off", Escape()),
    ):
        field.escape = torch_field.escape = esc
        rows.append(
            [
                label,
                1e3 * median_time(lambda: field.query(q, pts, grad=True, cull=True)),
                1e3 * median_time(lambda: torch_field.query(q, pts, grad=True, cull=True)),
                1e3 * median_time(lambda: field.query(q, pts, grad=True, cull=False)),
                1e3 * median_time(lambda: naive_query(field.model, q, pts, True)),
            ]
        )
    field.escape = torch_field.escape = shipped
    return rows


def run(model: str = "panda") -> str:
    field = load_field(model)
    robot = field.robot
    pts_all = torch.as_tensor(cloud())
    rng = torch.Generator().manual_seed(0)
    configs = robot.sample_configurations(64, generator=rng)
    rows = []
    torch_field = load_field(model)
    torch_field.engine = "torch"  # the reference engine, for comparison with the compiled one
    for label, grad in (("Dis", False), ("Dis+Grad", True)):
        ours_c, ours_t, ours_f, naive = [], [], [], []
        for n in SIZES:
            pts = pts_all[torch.randperm(len(pts_all), generator=rng)[:n]]
            reps = 30 if n <= 1000 else (10 if n <= 10_000 else 5)
            ours_c.append(_median_ms(lambda q: field.query(q, pts, grad=grad, cull=True), configs, reps))
            ours_t.append(_median_ms(lambda q: torch_field.query(q, pts, grad=grad, cull=True), configs, reps))
            ours_f.append(_median_ms(lambda q: field.query(q, pts, grad=grad, cull=False), configs, reps))
            naive.append(
                _median_ms(
                    lambda q: naive_query(field.model, q, pts, grad),
                    configs,
                    max(3, reps // 3) if n >= 10_000 else reps,
                )
            )
        rows += [
            [f"{label} ours (culled)", *ours_c],
            [f"{label} ours, torch engine (culled)", *ours_t],
            [f"{label} ours (no culling)", *ours_f],
            [f"{label} naive eager torch", *naive],
            [f"{label} speed-up culled / naive", *[f"{b / a:.1f}x" for a, b in zip(ours_c, naive)]],
        ]
    for k, v in PAPER.items():
        rows.append([f"paper {k}", *v])
    traj_pts = pts_all[torch.randperm(len(pts_all), generator=rng)[:1000]]
    traj = [
        [
            label,
            1e3 * median_time(lambda: field.query(configs, traj_pts, grad=True, cull=True)),
            1e3 * median_time(lambda: torch_field.query(configs, traj_pts, grad=True, cull=True)),
            1e3 * median_time(lambda: field.query(configs, traj_pts, grad=True, cull=False)),
            1e3 * median_time(lambda: naive_query(field.model, configs, traj_pts, True)),
        ]
        for label in ("64 configurations x 1e3 points, Dis+Grad",)
    ]
    traj += _colliding_case(field, torch_field, pts_all, rng)
    text = [
        f"# Query latency (ms, median), {robot.name}, {machine_line()}",
        "",
        "Command: `python -m cssdf.bench latency` (also `cssdf bench latency`, part of `make bench`).",
        "",
        markdown_table(["mode", *[f"{n:g}" for n in SIZES]], rows),
        "",
        markdown_table(
            ["trajectory case", "ours culled", "ours culled, torch engine", "ours no culling", "naive eager torch"],
            traj,
        ),
        "",
        "The colliding rows use configurations in which some sphere holds a cloud point: there the escape estimate "
        "(docs/query.md) runs for every held pair; 'escape off' is the same field without it, "
        "measured in the same run.",
        "",
        'Engines: `ours` is `field.engine = "auto"`: the compiled CPU kernel (`field/engines/kernel.py`), '
        "except for an unculled "
        "query of more than 4096 pairs or a batch of 48 or more configurations against at most 2e4 points, "
        "which run on torch, whose batched products are "
        "faster there (the trajectory case); the torch engine is the reference path "
        "(`field/engines/torch_engine.py`), which also serves GPUs. First query of a process: "
        "numba loads its cached kernel (~1 s; ~20 s to compile "
        "on a fresh install).",
        "",
        "Targets (2 cores): Dis+Grad <= 1 ms at 1e3 points, <= 20 ms at 1e5, >= 2x faster than naive at every size.",
    ]
    return "\n".join(text) + "\n"
