"""``cssdf generate``: sharded datasets of (x = [q; p], d, label, grad) with a JSON manifest.

Each shard is generated from its own seed (``seed``, shard index), so shards are independent: a killed
run resumes at the first missing shard, same seed gives identical data, and a shard is written to a
temporary file and renamed (never truncated). The manifest records robot, sphere-file hash, seed,
strategy, label mode, counts, BSR and class ratio, and every shard's sha256 (checked on resume and load).
Shards are ``.npz`` read with ``allow_pickle=False``: no pickle anywhere.
"""

from __future__ import annotations

import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from .._version import __version__
from .._io import atomic_write_json, file_sha256, read_json
from ..errors import FileFormatError, InvalidInputError
from ..robots.robot import Robot
from .labels import LABELS
from .ray_shards import ray_shard_results
from .sampling import BOXES, KNN, STRATEGIES

# _shard_samples: also read from here by experiments/label_audit.py, which runs against older checkouts too
from .shards import _shard_samples, _stats, generate_shard, shard_tools  # noqa: F401

MANIFEST = "manifest.json"


@dataclass(frozen=True)
class GenerateConfig:
    samples: int
    strategy: str = "complete"
    labels: str = "exact"
    seed: int = 0
    shard_size: int = 50_000
    hash_configs: int = 50_000
    hash_resolution: float = 0.1
    knn: str = "ckdtree"  # boundary-mining index: "ckdtree" or "hnsw" (faiss, for high-DoF robots)
    box: str = "extended"  # q sampling box: "extended" (the paper's) or "limits" (the robot's joint limits)
    group_size: int = 16  # configurations sharing one point p (fewer: more distinct points per sample)

    def __post_init__(self) -> None:
        if self.strategy not in STRATEGIES:
            raise InvalidInputError(f"unknown strategy '{self.strategy}': valid are {', '.join(STRATEGIES)}")
        if self.labels not in LABELS:
            raise InvalidInputError(f"unknown label mode '{self.labels}': valid are {', '.join(LABELS)}")
        if not (isinstance(self.samples, (int, np.integer)) and self.samples > 0):
            raise InvalidInputError(f"samples must be a positive integer, got {self.samples}")
        if self.knn not in KNN:
            raise InvalidInputError(f"unknown knn '{self.knn}': valid are {', '.join(KNN)}")
        if self.box not in BOXES:
            raise InvalidInputError(f"unknown box '{self.box}': valid are {', '.join(BOXES)}")
        if self.group_size < 1:
            raise InvalidInputError(f"group_size must be >= 1, got {self.group_size}")
        if self.shard_size <= 0:
            raise InvalidInputError(f"shard_size must be positive, got {self.shard_size}")


def _check_manifest(out: Path, robot: Robot, cfg: GenerateConfig) -> dict | None:
    path = out / MANIFEST
    if not path.exists():
        if any(out.glob("shard_*.npz")):
            raise FileFormatError(f"{out} holds shards but no {MANIFEST}: refusing to mix datasets")
        return None
    doc = read_json(path)
    if doc.get("robot") != robot.name or doc.get("spheres_sha256") != robot.description.spheres_sha256:
        raise FileFormatError(
            f"{out} holds a dataset of robot '{doc.get('robot')}' (sphere file {str(doc.get('spheres_sha256'))[:12]}), "
            f"not '{robot.name}'"
        )
    mine = asdict(cfg)
    theirs = {"box": "extended", "group_size": 16, **doc.get("config", {})}  # folders made before these options
    if theirs != mine:
        diff = sorted(k for k in mine if theirs.get(k) != mine[k])
        raise FileFormatError(f"{out} was generated with other settings ({', '.join(diff)}): use another folder")
    return doc


def generate(
    robot: Robot,
    out: str | os.PathLike,
    cfg: GenerateConfig,
    progress: bool = True,
    repair: bool = False,
    ray: str | None = None,
    workers: int = 0,
) -> dict:
    """Generate (or resume) a dataset in ``out``; returns the manifest.

    A shard the manifest lists whose bytes no longer match its sha256 stops the run with an error;
    with ``repair`` it is moved aside to ``*.corrupt`` (nothing is deleted) and generated again.
    ``ray``: ``"auto"`` (a local Ray instance of ``workers`` CPUs, default all) or a cluster address:
    shards become Ray tasks (data/ray_shards.py); this process still writes every shard and the
    manifest, and each shard's arrays are those of the path without Ray, bit for bit (tested).
    """
    from tqdm import tqdm

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    doc = _check_manifest(out, robot, cfg) or {
        "robot": robot.name,
        "spheres_sha256": robot.description.spheres_sha256,
        "package_version": __version__,
        "config": asdict(cfg),
        "shards": {},
    }
    n_shards = int(np.ceil(cfg.samples / cfg.shard_size))
    todo = []  # (index, requested samples) of the shards still to make
    for i in range(n_shards):
        n = min(cfg.shard_size, cfg.samples - i * cfg.shard_size)
        name = f"shard_{i:05d}.npz"
        path = out / name
        rec = doc["shards"].get(name)
        if rec and path.exists():
            if file_sha256(path) == rec["sha256"]:
                continue  # done before the interruption
            if not repair:
                raise FileFormatError(
                    f"shard {path} is corrupt (sha256 differs from the manifest): "
                    "rerun with --repair to set it aside and regenerate it"
                )
            os.replace(path, path.with_suffix(".npz.corrupt"))
        todo.append((i, n))
    t0 = time.perf_counter()
    made = 0
    with tqdm(
        total=cfg.samples,
        initial=cfg.samples - sum(n for _, n in todo),
        unit="samples",
        disable=not progress,
        desc=f"generate {robot.name}",
    ) as bar:  # closed on Ctrl-C too
        if ray is None:
            shards = _local_shards(robot, cfg, todo, doc)
        else:
            shards = ray_shard_results(robot, cfg, todo, ray, workers)
        for i, n, shard in shards:
            _write_shard(out, doc, f"shard_{i:05d}.npz", n, shard)
            made += n
            bar.update(n)
    dt = time.perf_counter() - t0
    counts = [r["count"] for r in doc["shards"].values()]
    w = np.array(counts, float)
    doc["counts"] = {
        "samples": int(w.sum()),
        "shards": len(counts),
        "failed_searches": sum(r.get("failed_searches", 0) for r in doc["shards"].values()),
    }
    doc["bsr"] = float(np.dot(w, [r["bsr"] for r in doc["shards"].values()]) / w.sum())
    doc["class_ratio"] = float(np.dot(w, [r["class_ratio"] for r in doc["shards"].values()]) / w.sum())
    if made:
        doc["last_run"] = {
            "samples": made,
            "seconds": dt,
            "samples_per_s": made / dt,
            "executor": "local" if ray is None else f"ray {ray}",
        }
    atomic_write_json(out / MANIFEST, doc)
    return doc


def _local_shards(robot: Robot, cfg: GenerateConfig, todo: list[tuple[int, int]], doc: dict):
    if not todo:
        return
    oracle, spatial_hash = shard_tools(robot, cfg)
    doc["spatial_hash"] = {
        "configs": cfg.hash_configs,
        "resolution": cfg.hash_resolution,
        "mib": spatial_hash.memory_bytes / 2**20,
        "build_s": spatial_hash.build_seconds,
    }
    for i, n in todo:
        yield i, n, generate_shard(robot, oracle, n, cfg, i, spatial_hash)


def _write_shard(out: Path, doc: dict, name: str, n: int, shard: dict[str, np.ndarray]) -> None:
    """Temp file + rename, then the manifest entry (also atomic): a kill leaves whole shards only."""
    path = out / name
    tmp = out / (name + ".tmp")
    with open(tmp, "wb") as f:
        np.savez(f, **shard)
    os.replace(tmp, path)
    kept = len(shard["d"])
    doc["shards"][name] = {"count": kept, "failed_searches": n - kept, "sha256": file_sha256(path), **_stats([shard])}
    atomic_write_json(out / MANIFEST, doc)


def load_shard(path: str | os.PathLike, expected_sha256: str | None = None) -> dict[str, np.ndarray]:
    path = Path(path)
    if expected_sha256 is not None and file_sha256(path) != expected_sha256:
        raise FileFormatError(f"shard {path} is corrupt (sha256 differs from the manifest)")
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in ("x", "d", "label", "grad")}
    except (OSError, ValueError, KeyError) as exc:
        raise FileFormatError(f"shard {path} cannot be read: {exc}") from exc
