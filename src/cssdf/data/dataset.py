"""A torch ``Dataset`` over a generated folder (all shards verified and loaded into memory)."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from .._io import read_json
from ..errors import FileFormatError, MissingFileError
from .generate import MANIFEST, load_shard


def dataset_folders(data: str | os.PathLike | Sequence[str | os.PathLike]) -> list[Path]:
    """One folder or several, as a list."""
    return [Path(data)] if isinstance(data, (str, os.PathLike)) else [Path(f) for f in data]


def read_manifest(folder: str | os.PathLike) -> dict:
    """A generated folder's manifest, checked to name its robot and list its shards (``{name: {"count",
    "sha256"}}``): a missing file is a :class:`MissingFileError`, anything else malformed a
    :class:`FileFormatError` naming the folder and the key."""
    path = Path(folder) / MANIFEST
    if not path.is_file():
        raise MissingFileError(f"no dataset in {folder}: {MANIFEST} not found")
    doc = read_json(path, "dataset manifest ")
    if not isinstance(doc, dict):
        raise FileFormatError(f"dataset manifest {path} must be a JSON object, got {type(doc).__name__}")
    if not isinstance(doc.get("robot"), str):
        raise FileFormatError(
            f"dataset manifest {path} lacks its robot's name ('robot'): not a folder cssdf generate wrote"
        )
    shards = doc.get("shards")
    if not isinstance(shards, dict) or not all(
        isinstance(r, dict) and {"count", "sha256"} <= set(r) for r in shards.values()
    ):
        raise FileFormatError(
            f"dataset manifest {path} lacks its shard list ('shards': name -> count, sha256): "
            "not a folder cssdf generate wrote"
        )
    return doc


class ShardDataset(torch.utils.data.Dataset):
    """Items ``(x (dof + dim,), d (), label (), grad (dof,))`` as float32 tensors, from one generated
    folder or several (concatenated in the order given; all for the same robot and sphere set).
    ``manifest`` is the first folder's, ``manifests`` every folder's."""

    def __init__(self, folder: str | os.PathLike | Sequence[str | os.PathLike]) -> None:
        folders = dataset_folders(folder)
        if not folders:
            raise MissingFileError("no dataset folder given")
        self.manifests, shards = [], []
        for f in folders:
            doc = read_manifest(f)
            first = self.manifests[0] if self.manifests else doc
            if (doc.get("robot"), doc.get("spheres_sha256")) != (first.get("robot"), first.get("spheres_sha256")):
                raise FileFormatError(
                    f"dataset {f} is for robot '{doc.get('robot')}' (spheres {str(doc.get('spheres_sha256'))[:12]}), "
                    f"{folders[0]} for '{first.get('robot')}' (spheres {str(first.get('spheres_sha256'))[:12]}): "
                    "they cannot be combined"
                )
            self.manifests.append(doc)
            shards += [load_shard(f / name, rec["sha256"]) for name, rec in sorted(doc["shards"].items())]
            if not doc["shards"]:
                raise FileFormatError(f"dataset {f} has no shards")
        self.manifest = self.manifests[0]
        self.x = torch.from_numpy(np.concatenate([s["x"] for s in shards]))
        self.d = torch.from_numpy(np.concatenate([s["d"] for s in shards]))
        self.label = torch.from_numpy(np.concatenate([s["label"] for s in shards]))
        self.grad = torch.from_numpy(np.concatenate([s["grad"] for s in shards]))

    def __len__(self) -> int:
        return len(self.d)

    def __getitem__(self, i):
        return self.x[i], self.d[i], self.label[i], self.grad[i]


def learnable(ds: ShardDataset, robot) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, int]:
    """``x, d, grad`` of the samples a network can learn, and how many were left out: those labelled
    ``-cap`` (no free configuration exists, e.g. a point inside a base-fixed sphere) have no boundary and
    no gradient to learn (a jump to ``-cap`` the network could only blur); the query engine answers them
    by geometry instead (docs/net.md)."""
    keep = ds.d > -0.999 * robot.cspace.cap
    return ds.x[keep], ds.d[keep], ds.grad[keep], int((~keep).sum())
