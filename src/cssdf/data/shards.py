"""One shard of a dataset: its samples, drawn from the shard's own seed ``(seed, index)``, and their
labels; the same function in this process (data/generate.py) and in a Ray task (data/ray_shards.py),
so a shard's arrays are the same bit for bit wherever it is made."""

from __future__ import annotations

import numpy as np

from ..groundtruth.oracle import Oracle, OracleConfig
from ..groundtruth.spatial_hash import SpatialHash
from ..robots.robot import Robot
from .labels import label_exact, label_paper
from .sampling import SamplingConfig, balance, base_samples, colliding, mine_boundary

BOUNDARY_BAND = 0.05  # rad: the paper's boundary band for BSR and the FPR/FNR metrics


def _shard_samples(robot: Robot, n: int, cfg, rng: np.random.Generator, scfg: SamplingConfig):
    """``cfg``: the ``GenerateConfig``."""
    q, p, group = base_samples(robot, n, rng, scfg, biased=cfg.strategy != "uniform")
    label = colliding(robot, q, p)
    if cfg.strategy in ("balanced", "complete"):
        q, p, group, label = balance(robot, q, p, group, label, rng, scfg)
    if cfg.strategy == "complete":
        q, p, group, label, _ = mine_boundary(robot, q, p, group, label, scfg)
    keep = rng.permutation(len(q))[:n]  # exactly n per shard, mixed
    return q[keep], p[keep], group[keep], label[keep]


def generate_shard(robot: Robot, oracle: Oracle, n: int, cfg, index: int, spatial_hash) -> dict[str, np.ndarray]:
    rng = np.random.default_rng([cfg.seed, index])
    scfg = SamplingConfig(knn=cfg.knn, box=cfg.box, group_size=cfg.group_size)
    q, p, group, label = _shard_samples(robot, n, cfg, rng, scfg)
    if cfg.labels == "exact":
        d, grad = label_exact(oracle, q, p)
    else:
        d, grad = label_paper(robot, q, p, group, label, scfg, oracle.cap, spatial_hash)
    return without_unknown(
        {
            "x": np.concatenate([q, p], 1).astype(np.float32),
            "d": d.astype(np.float32),
            "label": (d < 0).astype(np.uint8),
            "grad": grad.astype(np.float32),
        }
    )


def without_unknown(shard: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The shard less its NaN labels (the oracle verified no answer: groundtruth/oracle.py); the manifest
    counts them per shard (``failed_searches``)."""
    ok = np.isfinite(shard["d"])
    return shard if ok.all() else {k: v[ok] for k, v in shard.items()}


def _stats(shards: list[dict[str, np.ndarray]]) -> dict[str, float]:
    d = np.concatenate([s["d"] for s in shards])
    return {
        "bsr": float((np.abs(d) < BOUNDARY_BAND).mean()),
        "class_ratio": float((d < 0).mean()),
        "count": int(len(d)),
    }


def shard_tools(robot: Robot, cfg) -> tuple[Oracle, SpatialHash]:
    """The oracle and spatial hash every shard of ``cfg`` (a ``GenerateConfig``) is labelled with (the
    hash is seeded by ``cfg.seed``, so every process that builds it gets the same one)."""
    spatial_hash = SpatialHash.build(robot, cfg.hash_configs, cfg.hash_resolution, seed=cfg.seed)
    return Oracle(robot, OracleConfig(), spatial_hash=spatial_hash), spatial_hash
