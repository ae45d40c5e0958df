"""Generation on Ray (a local instance of 2 CPUs): the shards are the single-process path's, bit for
bit; a failed task is retried; a run resumes at the missing shards; an unreachable cluster fails fast."""

import json
import os
import time

import numpy as np
import pytest

pytest.importorskip("ray")

from cssdf.data.generate import MANIFEST, GenerateConfig, generate, load_shard  # noqa: E402
from cssdf.data.ray_shards import FAIL_ONCE_ENV, RayClusterError, check_address  # noqa: E402

CFG = GenerateConfig(samples=1500, shard_size=500, seed=3)


def _arrays(folder):
    doc = json.loads((folder / MANIFEST).read_text())
    return {name: load_shard(folder / name, rec["sha256"]) for name, rec in sorted(doc["shards"].items())}


def _same(a, b):
    return a.keys() == b.keys() and all(np.array_equal(a[s][k], b[s][k]) for s in a for k in a[s])


@pytest.mark.timeout(300)
def test_ray_shards_equal_local_ones_retry_and_resume(tmp_path, planar, monkeypatch):
    local = tmp_path / "local"
    generate(planar, local, CFG, progress=False, workers=2)
    markers = tmp_path / "markers"
    markers.mkdir()
    monkeypatch.setenv(FAIL_ONCE_ENV, str(markers))  # every shard's first attempt fails (ray_shards.py)
    ray_dir = tmp_path / "ray"
    doc = generate(planar, ray_dir, CFG, progress=False, ray="auto", workers=2)
    assert sorted(os.listdir(markers)) == ["shard_0", "shard_1", "shard_2"]  # each failed once, was retried
    assert doc["last_run"]["executor"] == "ray auto"
    assert _same(_arrays(local), _arrays(ray_dir))
    # a killed run: one shard missing from disk and manifest; the rerun makes that one only
    monkeypatch.delenv(FAIL_ONCE_ENV)
    man = json.loads((ray_dir / MANIFEST).read_text())
    del man["shards"]["shard_00001.npz"]
    (ray_dir / MANIFEST).write_text(json.dumps(man))
    (ray_dir / "shard_00001.npz").unlink()
    kept = (ray_dir / "shard_00000.npz").stat().st_mtime_ns
    doc = generate(planar, ray_dir, CFG, progress=False, ray="auto", workers=2)
    assert doc["last_run"]["samples"] == 500 and (ray_dir / "shard_00000.npz").stat().st_mtime_ns == kept
    assert _same(_arrays(local), _arrays(ray_dir))


def test_unreachable_cluster_fails_in_seconds(tmp_path, planar):
    t0 = time.perf_counter()
    with pytest.raises(RayClusterError, match="cannot be reached"):
        generate(planar, tmp_path / "d", CFG, progress=False, ray="127.0.0.1:9")
    assert time.perf_counter() - t0 < 30
    assert not (tmp_path / "d" / "shard_00000.npz").exists()
    with pytest.raises(ValueError, match="is not HOST:PORT"):
        check_address("head:port")
