"""Sharded generation: determinism, resume after a kill, manifests, bad input, the Dataset."""

import json

import numpy as np
import pytest
import torch

import cssdf
from cssdf.data import GenerateConfig, ShardDataset, generate, load_shard
from cssdf.data.sampling import colliding
from cssdf.errors import FileFormatError, InvalidInputError, MissingFileError

CFG = dict(samples=600, shard_size=200, hash_configs=3000)


def _gen(robot, out, **kw):
    return generate(robot, out, GenerateConfig(**{**CFG, **kw}), progress=False)


def test_same_seed_same_data(planar, tmp_path):
    a = _gen(planar, tmp_path / "a")
    b = _gen(planar, tmp_path / "b")
    assert [r["sha256"] for r in a["shards"].values()] == [r["sha256"] for r in b["shards"].values()]
    c = _gen(planar, tmp_path / "c", seed=1)
    assert a["shards"]["shard_00000.npz"]["sha256"] != c["shards"]["shard_00000.npz"]["sha256"]


def test_manifest_and_labels(planar, tmp_path):
    m = _gen(planar, tmp_path / "d")
    doc = json.loads((tmp_path / "d" / "manifest.json").read_text())
    assert (
        doc == m and doc["robot"] == "planar2" and doc["counts"] == {"samples": 600, "shards": 3, "failed_searches": 0}
    )
    assert 0 < doc["bsr"] < 1 and 0.3 < doc["class_ratio"] < 0.7  # complete strategy: near balanced
    s = load_shard(tmp_path / "d" / "shard_00000.npz")
    assert s["x"].shape == (200, 4) and s["grad"].shape == (200, 2) and s["x"].dtype == np.float32
    q, p = s["x"][:, :2].astype(np.float64), s["x"][:, 2:].astype(np.float64)
    # labels agree with the sphere model's collision test, gradients have unit length
    agree = (s["label"] == 1) == colliding(planar, q, p)
    assert agree.mean() > 0.97  # float32 storage can flip samples lying on the boundary (cssdf.data.relabel)
    fin = np.abs(s["d"]) < 5
    assert np.allclose(np.linalg.norm(s["grad"][fin], axis=1), 1, atol=1e-4)


def test_resume_after_kill(planar, tmp_path, monkeypatch):
    import importlib

    g = importlib.import_module("cssdf.data.generate")  # the module (the package exports the function)

    out = tmp_path / "r"
    real = g.generate_shard
    calls = {"n": 0}

    def dying(*a, **k):
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt  # killed while making the third shard
        return real(*a, **k)

    monkeypatch.setattr(g, "generate_shard", dying)
    with pytest.raises(KeyboardInterrupt):
        _gen(planar, out)
    assert sorted(p.name for p in out.glob("shard_*.npz")) == ["shard_00000.npz", "shard_00001.npz"]
    monkeypatch.setattr(g, "generate_shard", real)
    done = _gen(planar, out)
    ref = _gen(planar, tmp_path / "ref")
    assert [r["sha256"] for r in done["shards"].values()] == [r["sha256"] for r in ref["shards"].values()]
    assert not list(out.glob("*.tmp"))


def test_corrupt_shard_on_resume(planar, tmp_path):
    out = tmp_path / "c"
    _gen(planar, out)
    shard = out / "shard_00001.npz"
    shard.write_bytes(shard.read_bytes()[:100])
    with pytest.raises(FileFormatError, match=r"shard_00001.npz is corrupt .*--repair"):
        _gen(planar, out)
    with pytest.raises(FileFormatError, match=r"is corrupt"):
        ShardDataset(out)
    generate(planar, out, GenerateConfig(**CFG), progress=False, repair=True)
    assert (out / "shard_00001.npz.corrupt").exists()  # set aside, not lost
    assert len(ShardDataset(out)) == 600


def test_bad_input(planar, panda, tmp_path):
    with pytest.raises(InvalidInputError, match=r"^unknown strategy 'smart': valid are uniform, balanced, complete$"):
        GenerateConfig(samples=10, strategy="smart")
    with pytest.raises(InvalidInputError, match=r"^unknown label mode 'approx': valid are exact, paper$"):
        GenerateConfig(samples=10, labels="approx")
    with pytest.raises(InvalidInputError, match=r"^samples must be a positive integer, got 0$"):
        GenerateConfig(samples=0)
    out = tmp_path / "x"
    _gen(planar, out, samples=200)
    with pytest.raises(FileFormatError, match=r"holds a dataset of robot 'planar2' .*not 'panda'"):
        _gen(panda, out, samples=200)
    with pytest.raises(FileFormatError, match=r"was generated with other settings \(strategy\)"):
        _gen(planar, out, samples=200, strategy="uniform")
    with pytest.raises(MissingFileError, match=r"manifest.json not found"):
        ShardDataset(tmp_path / "nothing")


def test_dataset_and_strategies(planar, tmp_path):
    stats = {}
    for strategy in ("uniform", "balanced", "complete"):
        m = _gen(planar, tmp_path / strategy, strategy=strategy, samples=400)
        stats[strategy] = (m["bsr"], m["class_ratio"])
    assert stats["complete"][0] > stats["uniform"][0]  # boundary mining raises the boundary sample ratio
    ds = ShardDataset(tmp_path / "complete")
    x, d, label, grad = ds[0]
    assert len(ds) == 400 and x.shape == (4,) and grad.shape == (2,) and x.dtype == torch.float32
    loader = torch.utils.data.DataLoader(ds, batch_size=64)
    assert next(iter(loader))[0].shape == (64, 4)


def test_paper_labels(planar, tmp_path):
    m = _gen(planar, tmp_path / "p", labels="paper", samples=400)
    s = load_shard(tmp_path / "p" / "shard_00000.npz")
    assert m["config"]["labels"] == "paper" and np.isfinite(s["d"]).all()


def test_cli_generate(tmp_path, capsys):
    from cssdf.cli import main

    assert (
        main(
            ["generate", "--robot", "planar2", "--samples", "300", "--out", str(tmp_path / "g"), "--shard-size", "300"]
        )
        == 0
    )
    assert "300 samples in 1 shards" in capsys.readouterr().out
    assert main(["generate", "--robot", "planar2", "--samples", "-3", "--out", str(tmp_path / "h")]) == 2


def test_hnsw_boundary_mining_matches_ckdtree(panda):
    """faiss HNSW (optional, high-DoF robots) finds the same neighbours as the exact cKDTree here."""
    pytest.importorskip("faiss")
    from cssdf.data.sampling import nearest_opposite

    rng = np.random.default_rng(0)
    q = rng.uniform(-3, 3, (2000, 7))
    group = rng.integers(0, 4, 2000)
    label = rng.random(2000) < 0.4
    a = nearest_opposite(q, group, label, "ckdtree")
    b = nearest_opposite(q, group, label, "hnsw")
    assert (a == b).mean() > 0.95  # HNSW is approximate
    with pytest.raises(InvalidInputError, match=r"^unknown knn 'ball': valid are ckdtree, hnsw$"):
        GenerateConfig(samples=10, knn="ball")


def test_limits_box(panda, tmp_path):
    cfg = GenerateConfig(samples=300, strategy="uniform", box="limits", shard_size=300)
    generate(panda, tmp_path / "l", cfg, progress=False)
    q = ShardDataset(tmp_path / "l").x[:, :7]
    assert bool(panda.within_limits(q).all())  # uniform: no perturbation, every q inside the limits
    with pytest.raises(InvalidInputError, match="unknown box 'joint': valid are extended, limits"):
        GenerateConfig(samples=10, box="joint")
    with pytest.raises(InvalidInputError, match="group_size must be >= 1, got 0"):
        GenerateConfig(samples=10, group_size=0)


def test_group_size_sets_points_per_sample(planar, tmp_path):
    generate(
        planar,
        tmp_path / "g",
        GenerateConfig(samples=400, strategy="uniform", group_size=2, shard_size=400),
        progress=False,
    )
    p = ShardDataset(tmp_path / "g").x[:, 2:]
    assert len(torch.unique(p, dim=0)) > 120  # 200 groups of 2 (virtual-point groups share one point)


@pytest.mark.parametrize("name", ["planar2", "panda"])
def test_colliding_matches_sphere_distances(name):
    """The compiled point-in-sphere pass labels exactly what the distances to the spheres say."""
    robot = cssdf.load_robot(name)
    rng = np.random.default_rng(0)
    lo, hi = robot.lower.double().numpy(), robot.upper.double().numpy()
    q = lo - 0.3 + rng.random((4000, robot.dof)) * (hi - lo + 0.6)
    s, self_hit = robot.spheres_and_self_collision(q)
    dim = robot.workspace_dim
    k = rng.integers(0, robot.num_spheres, len(q))  # points around a random sphere: both sides of its surface
    p = s[np.arange(len(q)), k, :dim] + rng.normal(0, 1, (len(q), dim)) * s[np.arange(len(q)), k, dim : dim + 1]
    inside = (np.linalg.norm(s[..., :dim] - p[:, None, :], axis=-1) < s[..., dim]).any(-1)
    expected = inside | ((q < lo) | (q > hi)).any(-1) | self_hit
    assert 0.1 < inside.mean() < 0.9  # both classes present
    np.testing.assert_array_equal(colliding(robot, q, p), expected)


def test_relabel_recomputes_labels_at_the_stored_inputs(planar, tmp_path):
    from cssdf._io import atomic_write_json, file_sha256
    from cssdf.data.relabel import relabel

    _gen(planar, tmp_path / "r")
    path = tmp_path / "r" / "shard_00001.npz"
    good = load_shard(path)
    bad = dict(good, d=-good["d"], label=1 - good["label"])  # labels of other inputs, as older datasets had
    np.savez(path, **bad)
    doc = json.loads((tmp_path / "r" / "manifest.json").read_text())
    doc["shards"]["shard_00001.npz"]["sha256"] = file_sha256(path)
    atomic_write_json(tmp_path / "r" / "manifest.json", doc)
    out = relabel(tmp_path / "r", progress=False)
    fixed = load_shard(path)
    # the same samples, labelled at their float32 values (a few deep labels move more: the search from a
    # shifted start can end at another exit, docs/data.md)
    assert (np.abs(fixed["d"] - good["d"]) < 1e-5).mean() > 0.95
    assert (
        (fixed["label"] == 1)
        == colliding(planar, fixed["x"][:, :2].astype(np.float64), fixed["x"][:, 2:].astype(np.float64))
    ).all()
    tiny = np.abs(fixed["d"]) < 1e-5
    assert np.array_equal(fixed["grad"][tiny], bad["grad"][tiny])  # the stored boundary normal is kept there
    assert np.array_equal(fixed["x"], good["x"])
    assert all(r["relabelled"] for r in out["shards"].values()) and out["labels_at"].startswith("stored float32 inputs")
    assert ShardDataset(tmp_path / "r").d.shape == (600,)  # the manifest's hashes match the rewritten shards


def test_unknown_labels_are_dropped_and_counted(planar, tmp_path, monkeypatch):
    """A sample whose search verified nothing (NaN) never reaches a shard; the manifest counts it."""
    from cssdf.data import shards as gen_mod  # where a shard is labelled (locally and in a Ray task)

    real = gen_mod.label_exact

    def with_failures(oracle, q, p):
        d, g = real(oracle, q, p)
        d = d.copy()
        d[::50] = np.nan  # as the oracle reports a failed search
        return d, g

    monkeypatch.setattr(gen_mod, "label_exact", with_failures)
    m = _gen(planar, tmp_path / "f")
    assert m["counts"] == {"samples": 588, "shards": 3, "failed_searches": 12}
    s = load_shard(tmp_path / "f" / "shard_00000.npz")
    assert len(s["d"]) == 196 and np.isfinite(s["d"]).all()
