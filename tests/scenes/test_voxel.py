"""scenes/voxel.py: one measured point per occupied voxel, in input order; bad sizes refused."""

import numpy as np
import pytest

from cssdf.errors import InvalidInputError
from cssdf.scenes import voxel_downsample


def test_one_point_per_voxel_kept_from_the_input():
    rng = np.random.default_rng(0)
    p = rng.uniform(-0.5, 0.5, (5000, 3)).astype(np.float32)
    out = voxel_downsample(p, 0.1)
    cells = np.floor(out / 0.1).astype(int)
    assert len(np.unique(cells, axis=0)) == len(out)  # one per voxel
    assert len(np.unique(np.floor(p / 0.1).astype(int), axis=0)) == len(out)  # every occupied voxel
    rows = {tuple(r) for r in p.tolist()}
    assert all(tuple(r) in rows for r in out.tolist())  # measured points, not centroids
    idx = [int(np.flatnonzero((p == r).all(1))[0]) for r in out[:50]]
    assert idx == sorted(idx)  # input order


def test_two_d_and_empty_and_bad_sizes():
    p = np.array([[0.01, 0.01], [0.02, 0.03], [0.5, 0.5], [-0.01, 0.0]])
    assert voxel_downsample(p, 0.1).tolist() == [[0.01, 0.01], [0.5, 0.5], [-0.01, 0.0]]
    assert voxel_downsample(np.zeros((0, 3)), 0.02).shape == (0, 3)
    for bad in (0.0, -1.0, float("nan"), True):
        with pytest.raises(InvalidInputError, match="voxel size"):
            voxel_downsample(p, bad)
    with pytest.raises(InvalidInputError, match="from the origin"):
        voxel_downsample(np.array([[1e9, 0.0]]), 0.01)
