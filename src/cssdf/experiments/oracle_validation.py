"""Validation of the exact oracle (``python -m cssdf.experiments.oracle_validation``).

planar2: the oracle against brute force (2048^2 grid, exact distance transforms) for random points and
configurations, near and far, inside and outside. panda: adversarial search on random pairs near the
arm (uniform ball samples plus projections). Writes ``results/oracle_validation.md``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from .._io import atomic_write_text
from ..groundtruth.brute_force import grid_axes, point_grid, self_grid, signed_edt
from ..groundtruth.oracle import Oracle, oracle_for
from ..groundtruth.spatial_hash import SpatialHash
from ..groundtruth.validation import adversarial_point_check
from ..robots.registry import load_robot
from .._tables import markdown_table


def planar_rows(points: int, queries: int, n: int = 2048, seed: int = 0) -> list[list[object]]:
    robot = load_robot("planar2")
    orc = oracle_for(robot)
    axis, cell = grid_axes(robot, n)
    rng = np.random.default_rng(seed)
    rows = []
    errs_all = []
    for k in range(points + 1):
        if k < points:
            # uniform over the reachable annulus (outside the base circle, which always collides)
            r, a = np.sqrt(rng.uniform(0.25**2, 6.1**2)), rng.uniform(-np.pi, np.pi)
            p = r * np.array([np.cos(a), np.sin(a)])
            d_grid = signed_edt(point_grid(robot, p, n), cell)
            name = f"point ({p[0]:+.2f}, {p[1]:+.2f})"
        else:
            d_grid = signed_edt(self_grid(robot, n), cell)
            name = "self-collision"
        idx = np.concatenate(
            [
                rng.integers(0, n, (queries // 2, 2)),
                np.argwhere(np.abs(d_grid) < 0.1)[rng.integers(0, max(1, (np.abs(d_grid) < 0.1).sum()), queries // 2)],
            ]
        )
        q = axis[idx]
        if k < points:
            d, _, _ = orc.point_distance(q, np.repeat(p[None], len(q), 0))
        else:
            d, _, _ = orc.self_distance(q)
        edge = np.minimum(q + np.pi, np.pi - q).min(1)
        ok = (np.abs(d) < edge - 3 * cell) & (np.abs(d) < orc.cap)
        if k == points:
            ok &= d < edge - 1e-9  # decided by self-collision, not by a limit (the grid's edge)
        err = np.abs(d - d_grid[idx[:, 0], idx[:, 1]])[ok]
        errs_all.append(err)
        if len(err) == 0:
            continue
        rows.append([name, int(ok.sum()), float((d[ok] < 0).mean()), err.mean(), err.max(), err.max() / cell])
    e = np.concatenate(errs_all)
    rows.append(["all", len(e), float("nan"), e.mean(), e.max(), e.max() / cell])
    return rows


def panda_report(pairs: int, samples: int, seed: int = 0, hashed: bool = False):
    robot = load_robot("panda")
    rng = np.random.default_rng(seed)
    q = robot.sample_configurations(pairs, torch.Generator().manual_seed(seed)).double().numpy()
    S = robot.spheres(q + rng.normal(0, 0.3, q.shape))
    P = S[np.arange(pairs), rng.integers(0, robot.num_spheres, pairs), :3] + rng.normal(0, 0.1, (pairs, 3))
    t0 = time.perf_counter()
    oracle = oracle_for(robot)
    if hashed:
        oracle = Oracle(
            robot, spatial_hash=SpatialHash.build(robot, 50_000, 0.1, seed=seed)
        )  # as `cssdf generate` labels
    rep = adversarial_point_check(oracle, q, P, samples=samples, seed=seed + 1)
    return rep, time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m cssdf.experiments.oracle_validation",
    )
    ap.add_argument("--planar-points", type=int, default=12)
    ap.add_argument("--queries", type=int, default=400)
    ap.add_argument("--pairs", type=int, default=1000)
    ap.add_argument("--samples", type=int, default=10000)
    ap.add_argument("--out", default="results/oracle_validation.md")
    a = ap.parse_args(argv)
    rows = planar_rows(a.planar_points, a.queries)
    cap = oracle_for(load_robot("panda")).cap
    panda = ""
    for hashed, how in (
        (False, "oracle without a spatial hash (as `cspace_distance` answers)"),
        (True, "oracle with the spatial hash (as `cssdf generate` labels)"),
    ):
        rep, dt = panda_report(a.pairs, a.samples, hashed=hashed)
        o = rep.overestimate
        fin = np.abs(rep.d) < cap
        panda += (
            f"{how}: {rep.summary()}\n\n"
            f"Pairs: {int((rep.d < 0).sum())} inside, {int(((rep.d > 0) & fin).sum())} outside with a contact, "
            f"{int((~fin).sum())} without a contact found (+cap). "
            f"Overestimates > 0.01 rad: {int((o > 0.01).sum())} pairs "
            f"(target < 1 %). Time {dt:.0f} s.\n\n"
        )
    text = (
        "<!-- made by: python -m cssdf.experiments.oracle_validation "
        f"--planar-points {a.planar_points} --queries {a.queries} --pairs {a.pairs} --samples {a.samples} -->\n"
        "## Oracle validation\n\n### planar2 against brute force (2048^2 grid, exact EDT; cell = 0.00307 rad)\n\n"
        "Queries: half uniform, half within 0.1 rad of the boundary; "
        "only where the nearest boundary lies inside the grid.\n\n"
        + markdown_table(["set", "queries", "inside share", "MAE (rad)", "max error (rad)", "max error (cells)"], rows)
        + (
            "\n\nTargets: MAE <= 0.005 rad, max error <= 2 cells.\n\n### panda: adversarial search "
            f"({a.pairs} pairs near the arm, {a.samples} ball samples + 64 projections each)\n\n"
        )
        + panda
    )
    atomic_write_text(a.out, text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
