"""How much search the oracle needs: speed and overestimates of search settings against a reference.

``python -m cssdf.experiments.oracle_effort`` labels complete-strategy Panda samples (with the spatial
hash, as ``cssdf generate`` does) with a reference configuration that searches far more (80 iterations,
5 perturbed starts for both terms, 4096 / 1024 ball draws), then with the current defaults and the
earlier defaults, and writes ``results/oracle_effort.md``. Every answer is an upper bound of the true
distance, so a setting overestimates where its |d| exceeds the reference's.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from .._io import atomic_write_text
from .._tables import markdown_table
from ..data.generate import GenerateConfig, _shard_samples
from ..data.sampling import SamplingConfig
from ..groundtruth.oracle import Oracle, OracleConfig
from ..groundtruth.spatial_hash import SpatialHash
from ..robots.registry import load_robot

REFERENCE = OracleConfig(
    iterations=80,
    perturbations=(0.2, 0.5, 1.0, 0.3, 0.7),
    hashed_perturbations=(0.2, 0.5, 1.0, 0.3, 0.7),
    self_perturbations=5,
    ball_samples=4096,
    hashed_ball_samples=4096,
    self_ball_samples=1024,
    retry_ball_samples=8192,
)
EARLIER = OracleConfig(
    iterations=40,
    perturbations=(0.2, 0.5, 1.0),
    hashed_perturbations=(0.2, 0.5, 1.0),
    self_perturbations=2,
    ball_samples=1024,
    hashed_ball_samples=1024,
    self_ball_samples=128,
)  # the heavier search that the defaults were measured against


def _label(robot, cfg: OracleConfig, spatial_hash, q, p) -> tuple[np.ndarray, float]:
    oracle = Oracle(robot, cfg, spatial_hash=spatial_hash)
    oracle.composite(q[:20], p[:20])  # compiled outside the timing
    t0 = time.perf_counter()
    d = oracle.composite(q, p)[0]
    return d, time.perf_counter() - t0


def run(samples: int = 4000, seed: int = 5) -> str:
    robot = load_robot("panda")
    h = SpatialHash.build(robot, 50_000, 0.1, seed=0)
    q, p, _, _ = _shard_samples(
        robot, samples, GenerateConfig(samples=samples), np.random.default_rng(seed), SamplingConfig()
    )
    ref, t_ref = _label(robot, REFERENCE, h, q, p)
    rows = [["reference", len(q) / t_ref, 0.0, 0.0, 0.0]]
    for name, cfg in (("earlier defaults", EARLIER), ("current defaults", OracleConfig())):
        d, dt = _label(robot, cfg, h, q, p)
        over = np.abs(d) - np.abs(ref)  # > 0: farther than the reference's boundary
        rows.append(
            [
                name,
                len(q) / dt,
                100 * float((over > 0.01).mean()),
                100 * float((over > 0.001).mean()),
                float(over.max()),
            ]
        )
    table = markdown_table(
        ["setting", "samples/s", "over > 0.01 rad (%)", "over > 0.001 rad (%)", "max over (rad)"], rows
    )
    return (
        f"<!-- made by: python -m cssdf.experiments.oracle_effort --samples {samples} --seed {seed} -->\n"
        f"## Oracle search effort ({len(q)} complete-strategy Panda samples, spatial hash, "
        f"this machine's threads)\n\n{table}\n"
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m cssdf.experiments.oracle_effort",
    )
    ap.add_argument("--samples", type=int, default=4000)
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--out", default="results/oracle_effort.md")
    a = ap.parse_args(argv)
    text = run(a.samples, a.seed)
    atomic_write_text(a.out, text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
