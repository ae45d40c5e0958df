"""Query latency where planners and controllers live: free configurations near obstacles.

How the inputs are drawn (every table says so too):
- **obstacle-decided** (experiments/obstacle_decided.py): configurations uniform in the joint limits,
  kept where the shipped field (against a 1e4-point subsample of the scene cloud at 5 mm spacing)
  says free (``d > 0``) and the deciding point is an obstacle point (``index >= 0``: neither
  self-collision nor a joint limit decides), binned by that clearance. One configuration per query
  (Dis+Grad), a different one each repetition, against seeded subsamples of 1e3 / 1e4 / 1e5 points of the same cloud.
- **horizon**: ``H = 10`` consecutive states 1 cm of joint travel apart along a straight joint-space
  motion from an obstacle-decided configuration (clearance 0.1-0.6 rad), every state free, against 1e4
  points, in one call (an MPC horizon).
- **edge check**: 20 states evenly along a 0.3 rad joint-space edge from such a configuration, every
  state free, against 1e3 points, in one call (a planner's edge check).
Beside each: the same field with culling off and the naive eager baseline (the same network on every
pair in plain torch with autograd, eq. 4), measured in the same run.
"""

from __future__ import annotations

import statistics
import time

import torch

from .._tables import markdown_table
from ..experiments.obstacle_decided import obstacle_decided, subsample
from ..field.pretrained import load_field
from ..scenes.scene import Scene
from .latency import naive_query
from .timing import machine_line

SIZES = (1_000, 10_000, 100_000)
SCENES = ("bookshelf_small", "table_pick")
# rad: the truncation column (query(..., max_distance=TAU)), what a controller whose constraint is
# inactive beyond it pays
TAU = 0.2


def _per_config_ms(fn, configs: torch.Tensor, repeats: int) -> float:
    """Median over ``repeats`` calls cycling through ``configs`` (one configuration per call)."""
    fn(configs[:1])
    times = []
    for k in range(repeats):
        t0 = time.perf_counter()
        fn(configs[k % len(configs)][None])
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


def _motion(field, cloud: torch.Tensor, q0: torch.Tensor, states: int, step: float, seed: int) -> torch.Tensor | None:
    """``states`` configurations ``q0 + k step u`` (u a seeded random unit direction), all free against
    ``cloud``; None if some state is not."""
    gen = torch.Generator().manual_seed(seed)
    u = torch.randn(field.robot.dof, generator=gen)
    u = u / u.norm()
    qs = q0[None] + step * torch.arange(states, dtype=q0.dtype)[:, None] * u[None]
    ok = (field.query(qs, cloud, grad=False).distance > 0).all() and bool(field.robot.within_limits(qs).all())
    return qs if ok else None


def _motions(field, cloud, starts: torch.Tensor, states: int, step: float, count: int = 4) -> list[torch.Tensor]:
    out = []
    for k, q0 in enumerate(starts):
        for seed in range(8):
            m = _motion(field, cloud, q0, states, step, 100 * k + seed)
            if m is not None:
                out.append(m)
                break
        if len(out) == count:
            break
    return out


def _batch_ms(fn, batches: list[torch.Tensor], repeats: int = 5) -> float:
    fn(batches[0])
    times = []
    for k in range(repeats * len(batches)):
        t0 = time.perf_counter()
        fn(batches[k % len(batches)])
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


def _evaluated(field, configs: torch.Tensor, pts: torch.Tensor) -> float:
    return statistics.mean(field.query_with_stats(q[None], pts)[1].evaluated for q in configs)


def _unfiltered(field, fn):
    field.reach_filter = False
    try:
        return fn()
    finally:
        field.reach_filter = True


def scene_rows(field, name: str) -> tuple[list[list], list[list]]:
    cloud = torch.as_tensor(Scene.benchmark(name).point_cloud(0.005))
    bins = obstacle_decided(field, cloud)
    rows = []
    for (lo, hi), configs in bins.items():
        for n in SIZES:
            if len(configs) == 0:
                rows.append([name, f"{lo:g}-{hi:g}", f"{n:g}", 0, "-", "-", "-", "-", "-", "-", "-"])
                continue
            pts = subsample(cloud, n, 1)
            reps = 3 * len(configs) if n < 100_000 else len(configs)
            ours = _per_config_ms(lambda q: field.query(q, pts), configs, reps)
            cut = _per_config_ms(lambda q: field.query(q, pts, max_distance=TAU), configs, reps)
            cut_off = _unfiltered(
                field, lambda: _per_config_ms(lambda q: field.query(q, pts, max_distance=TAU), configs, reps)
            )
            full = _per_config_ms(lambda q: field.query(q, pts, cull=False), configs, max(2, reps // 3))
            naive = _per_config_ms(
                lambda q: naive_query(field.model, q, pts, True), configs, 2 if n >= 100_000 else max(2, reps // 3)
            )
            rows.append(
                [
                    name,
                    f"{lo:g}-{hi:g}",
                    f"{n:g}",
                    len(configs),
                    ours,
                    _evaluated(field, configs, pts),
                    full,
                    naive,
                    f"{naive / ours:.1f}x",
                    cut,
                    cut_off,
                ]
            )
    starts = torch.cat([bins[(0.1, 0.3)], bins[(0.3, 0.6)]])
    batch_rows = []
    for label, states, step, n in (
        ("horizon H = 10, 1 cm apart", 10, 0.01, 10_000),
        ("edge check, 20 states over 0.3 rad", 20, 0.3 / 19, 1_000),
    ):
        pts = subsample(cloud, n, 2)
        motions = _motions(field, cloud, starts, states, step)
        if not motions:
            batch_rows.append([name, label, f"{n:g}", 0, "-", "-", "-", "-", "-", "-", "-"])
            continue
        ours = _batch_ms(lambda qs: field.query(qs, pts), motions)
        cut = _batch_ms(lambda qs: field.query(qs, pts, max_distance=TAU), motions)
        cut_off = _unfiltered(field, lambda: _batch_ms(lambda qs: field.query(qs, pts, max_distance=TAU), motions))
        full = _batch_ms(lambda qs: field.query(qs, pts, cull=False), motions, 2)
        naive = _batch_ms(lambda qs: naive_query(field.model, qs, pts, True), motions, 2)
        ev = statistics.mean(field.query_with_stats(m, pts)[1].evaluated for m in motions)
        batch_rows.append(
            [name, label, f"{n:g}", len(motions), ours, ev, full, naive, f"{naive / ours:.1f}x", cut, cut_off]
        )
    return rows, batch_rows


def run(model: str = "panda") -> str:
    field = load_field(model)
    field.warmup(quiet=True)
    rows, batch_rows = [], []
    for name in SCENES:
        r, b = scene_rows(field, name)
        rows += r
        batch_rows += b
    timings = [  # the columns both tables time
        "ours ms",
        "rows evaluated",
        "no culling ms",
        "naive eager ms",
        "naive / ours",
        f"ours, max_distance {TAU:g} ms",
        "same, reach filter off ms",
    ]
    head = ["scene", "clearance (rad)", "points", "configs", *timings]
    text = [
        f"# Query latency near obstacles (ms, median), {field.robot.name}, {machine_line()}",
        "",
        "Command: `python -m cssdf.bench near_obstacles` (part of `make bench`).",
        "",
        __doc__.split("\n\n", 1)[1].split("Beside each")[0].strip(),
        "",
        "## Obstacle-decided configurations, one per query, Dis+Grad",
        "",
        markdown_table(head, rows),
        "",
        "## Several configurations in one call, Dis+Grad",
        "",
        markdown_table(
            ["scene", "case", "points", "motions", *timings],
            batch_rows,
        ),
        "",
        "`rows evaluated`: network rows per query (`QueryStats.evaluated`, the self term's included), "
        "mean over the configurations. "
        f"`max_distance {TAU:g}`: the truncated query (exact below {TAU:g} rad, "
        f"certified >= {TAU:g} above: docs/query.md, Culling); "
        "it does not count towards the targets. `reach filter off`: the same truncated query "
        "with `field.reach_filter = False` "
        "(docs/query.md, Reach filter), measured in the same run.",
        "",
        "Targets (2 cores): obstacle-decided, clearance 0.1-0.6 rad: <= 1 ms at 1e4 points, <= 10 ms at 1e5; "
        "horizon H = 10 x 1e4: <= 2 ms; edge check 20 x 1e3: <= 1 ms.",
    ]
    return "\n".join(text) + "\n"
