"""Audit of the oracle's labels on a generation recipe's inputs: how many are ``-cap``, how many unknown.

    python -m cssdf.experiments.label_audit --robot panda --samples 25000 --seed 23 --box limits \
        --group-size 1 --save out/audit_new.npz [--against out/audit_old.npz]

Draws the inputs of one shard of ``cssdf generate`` with those settings, labels them with the exact
oracle (the same spatial hash as generate), and prints the counts: ``-cap`` (no free configuration
exists), NaN (the search verified nothing: dropped by generate), each status code. ``--against`` compares
with labels saved by another run on the same inputs (e.g. an older checkout, run as a file with
``PYTHONPATH`` pointing at its ``src``; it uses only APIs both have): how many ``-cap`` labels were
failed searches there, and how many labels moved.
"""

from __future__ import annotations

import argparse

import numpy as np

# absolute: the file also runs against an older checkout's src (module doc); these names are in both
from cssdf.data.generate import GenerateConfig, _shard_samples
from cssdf.data.sampling import SamplingConfig
from cssdf.groundtruth.oracle import Oracle
from cssdf.groundtruth.spatial_hash import SpatialHash
from cssdf.robots.registry import load_robot


def audit(robot_name: str, samples: int, seed: int, box: str, group_size: int):
    robot = load_robot(robot_name)
    cfg = GenerateConfig(samples=samples, seed=seed, box=box, group_size=group_size, shard_size=samples)
    scfg = SamplingConfig(knn=cfg.knn, box=cfg.box, group_size=cfg.group_size)
    q, p, _, _ = _shard_samples(robot, samples, cfg, np.random.default_rng([cfg.seed, 0]), scfg)
    h = SpatialHash.build(robot, cfg.hash_configs, cfg.hash_resolution, seed=cfg.seed)
    oracle = Oracle(robot, spatial_hash=h)
    d, _, _, status = oracle.composite(q, p)
    return q, p, d, status, oracle.cap


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m cssdf.experiments.label_audit", description=__doc__.splitlines()[0])
    ap.add_argument("--robot", required=True)
    ap.add_argument("--samples", type=int, default=25000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--box", default="extended")
    ap.add_argument("--group-size", type=int, default=16)
    ap.add_argument("--save")
    ap.add_argument("--against")
    args = ap.parse_args(argv)
    q, p, d, st, cap = audit(args.robot, args.samples, args.seed, args.box, args.group_size)
    neg_cap = d <= -cap + 1e-9
    codes = {int(c): int((st == c).sum()) for c in np.unique(st)}
    print(
        f"{args.robot}: {len(d)} samples; -cap {int(neg_cap.sum())}, NaN {int(np.isnan(d).sum())}; "
        f"status counts {codes}"
    )
    if args.save:
        np.savez(args.save, q=q, p=p, d=d, status=st)
    if args.against:
        z = np.load(args.against)
        if not (np.array_equal(z["q"], q) and np.array_equal(z["p"], p)):
            raise SystemExit("--against holds labels of other inputs")
        do, so = z["d"], z["status"]
        was_cap = do <= -cap + 1e-9
        both = ~np.isnan(d) & ~np.isnan(do)
        moved = both & (np.abs(d - do) > 1e-6)
        print(
            f"against {args.against}: there -cap {int(was_cap.sum())} "
            f"({int((was_cap & (so == 4)).sum())} from failed searches, "
            f"status 4); of those here -cap {int((was_cap & neg_cap).sum())}, "
            f"NaN {int((was_cap & np.isnan(d)).sum())}, "
            f"finite {int((was_cap & ~neg_cap & ~np.isnan(d)).sum())}; "
            f"NaN here where there was a value above -cap {int((np.isnan(d) & ~was_cap & ~np.isnan(do)).sum())}; "
            f"labels moved by > 1e-6 rad {int(moved.sum())} "
            f"(largest {float(np.abs(d - do)[moved].max()) if moved.any() else 0:.4f} rad)"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
