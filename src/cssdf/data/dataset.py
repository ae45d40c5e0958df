"""A torch ``Dataset`` over a generated folder (all shards verified and loaded into memory)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import torch

from .._io import read_json
from ..errors import FileFormatError, MissingFileError
from .generate import MANIFEST, load_shard


class ShardDataset(torch.utils.data.Dataset):
    """Items ``(x (dof + dim,), d (), label (), grad (dof,))`` as float32 tensors."""

    def __init__(self, folder: str | os.PathLike) -> None:
        folder = Path(folder)
        path = folder / MANIFEST
        if not path.exists():
            raise MissingFileError(f"no dataset in {folder}: {MANIFEST} not found")
        self.manifest = read_json(path)
        shards = [load_shard(folder / name, rec["sha256"]) for name, rec in sorted(self.manifest["shards"].items())]
        if not shards:
            raise FileFormatError(f"dataset {folder} has no shards")
        self.x = torch.from_numpy(np.concatenate([s["x"] for s in shards]))
        self.d = torch.from_numpy(np.concatenate([s["d"] for s in shards]))
        self.label = torch.from_numpy(np.concatenate([s["label"] for s in shards]))
        self.grad = torch.from_numpy(np.concatenate([s["grad"] for s in shards]))

    def __len__(self) -> int:
        return len(self.d)

    def __getitem__(self, i):
        return self.x[i], self.d[i], self.label[i], self.grad[i]
