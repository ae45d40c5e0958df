"""Relabel a dataset at its stored (float32) inputs: ``python -m cssdf.data.relabel FOLDER [FOLDER ...]``.

Why: the generator labels the float64 samples it draws and stores them as float32. Rounding moves q by
up to ~1e-7 rad, enough to flip the sign of a boundary-mined sample (|d| ~ 1e-6 rad) and so to count it
as a boundary false positive or negative of any model that is right about the stored input. Relabelling
keeps every sample and recomputes its label with the (current) oracle at the stored inputs. One
exception: where the new ``|d| < GRAD_TRUST`` the stored gradient is kept. There the label gradient
``(q - q_b) / d`` divides the projection's own error by a tiny d (measured on panda_limits_test: 88 % of
the gradients that changed by more than 8 degrees had |d| < 1e-5), while the stored one, 1e-7 rad away,
is the same boundary normal computed at a larger d. Shards are rewritten atomically and marked in the
manifest one by one, so a killed run resumes where it stopped.
Kept as a tool rather than folded into the generator: labelling the rounded inputs there would make
every boundary sample's gradient that noisy.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import numpy as np

from .._io import atomic_write_json, file_sha256
from ..errors import InvalidInputError
from ..groundtruth.oracle import Oracle, OracleConfig
from ..groundtruth.spatial_hash import SpatialHash
from ..robots.registry import load_robot
from ..robots.robot import check_robot
from .dataset import read_manifest
from .generate import MANIFEST, load_shard
from .shards import _stats, without_unknown
from .labels import label_exact

GRAD_TRUST = 1e-5  # rad: below this |d| the stored gradient is kept (module doc)


def relabel(folder: str | os.PathLike, progress: bool = True, robot=None) -> dict:
    """Exact labels of every stored input of ``folder``; returns the updated manifest. ``robot``
    defaults to the registered robot the manifest names (pass it for a URDF robot)."""
    from tqdm import tqdm

    out = Path(folder)
    doc = read_manifest(out)
    if robot is None:
        robot = load_robot(doc["robot"])
    check_robot(doc, robot, f"dataset {folder}")
    cfg = doc["config"]
    if cfg.get("labels") != "exact":
        raise InvalidInputError(
            f"{folder} has '{cfg.get('labels')}' labels; only exact-labelled datasets are relabelled"
        )
    hashed = SpatialHash.build(robot, cfg["hash_configs"], cfg["hash_resolution"], seed=cfg["seed"])
    oracle = Oracle(robot, OracleConfig(), spatial_hash=hashed)
    names = sorted(doc["shards"])
    with tqdm(
        total=sum(doc["shards"][n]["count"] for n in names),
        unit="samples",
        disable=not progress,
        desc=f"relabel {out.name}",
    ) as bar:  # closed before a Ctrl-C's message, which is then the last line
        for name in names:
            rec = doc["shards"][name]
            if rec.get("relabelled"):
                bar.update(rec["count"])
                continue
            shard = load_shard(out / name, rec["sha256"])
            x = shard["x"].astype(np.float64)  # the stored inputs, exactly
            d, grad = label_exact(oracle, x[:, : robot.dof], x[:, robot.dof :])
            grad = np.where((np.abs(d) < GRAD_TRUST)[:, None], shard["grad"], grad)
            shard.update(d=d.astype(np.float32), label=(d < 0).astype(np.uint8), grad=grad.astype(np.float32))
            shard = without_unknown(shard)
            tmp = out / (name + ".tmp")
            with open(tmp, "wb") as f:
                np.savez(f, **shard)
            os.replace(tmp, out / name)
            failed = rec.get("failed_searches", 0) + rec["count"] - len(shard["d"])
            doc["shards"][name] = {
                "count": len(shard["d"]),
                "failed_searches": failed,
                "sha256": file_sha256(out / name),
                **_stats([shard]),
                "relabelled": True,
            }
            atomic_write_json(out / MANIFEST, doc)
            bar.update(rec["count"])
    w = np.array([r["count"] for r in doc["shards"].values()], float)
    doc["bsr"] = float(np.dot(w, [r["bsr"] for r in doc["shards"].values()]) / w.sum())
    doc["class_ratio"] = float(np.dot(w, [r["class_ratio"] for r in doc["shards"].values()]) / w.sum())
    doc["labels_at"] = f"stored float32 inputs (python -m cssdf.data.relabel; gradients kept where |d| < {GRAD_TRUST})"
    atomic_write_json(out / MANIFEST, doc)
    return doc


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m cssdf.data.relabel", description=__doc__.splitlines()[0])
    p.add_argument("folders", nargs="+")
    args = p.parse_args(argv)
    for folder in args.folders:
        relabel(folder)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
