import json

import numpy as np
import pytest
import torch

from cssdf.data.dataset import ShardDataset
from cssdf.errors import FileFormatError, RobotModelError
from cssdf.net import NetConfig, TrainConfig, load_checkpoint, train
from cssdf.net.metrics import evaluate_folder


def test_small_planar_training_learns(planar_model, planar_data, planar):
    res = planar_model
    d = ShardDataset(planar_data).d.numpy()
    baseline = float(np.abs(d - np.median(d)).mean())  # best constant predictor
    # validation on points never trained on (split="point"): 0.124 rad measured; the constant predictor 0.314
    assert res.val.mae < 0.2 and res.val.mae < 0.5 * baseline, (res.val.mae, baseline)
    assert res.val.grad_similarity > 0.5
    meta = json.loads(res.checkpoint.read_text())
    assert (
        meta["robot"] == "planar2"
        and meta["dataset"]["samples"] == 4000
        and meta["metrics"]["validation"]["mae"] == res.val.mae
    )
    # the stored model is the reported one
    model, _ = load_checkpoint(res.checkpoint, robot=planar)
    assert (
        evaluate_folder(model, planar_data, planar).samples
        == 4000 - json.loads(res.checkpoint.read_text())["dataset"]["dropped_everywhere_colliding"]
    )


def test_resume_reproduces_uninterrupted_run(planar, planar_data, tmp_path):
    net = NetConfig.for_robot(planar, width=16, depth=1)
    cfg = TrainConfig(epochs=4, batch_size=256)
    full = train(planar, planar_data, tmp_path / "full", cfg, net, progress=False)
    train(
        planar, planar_data, tmp_path / "part", TrainConfig(epochs=2, batch_size=256), net, progress=False
    )  # "killed" after 2
    resumed = train(planar, planar_data, tmp_path / "part", cfg, net, progress=False)
    assert resumed.epochs == 4
    for a, b in zip(full.model.state_dict().values(), resumed.model.state_dict().values()):
        assert torch.equal(a, b)


def test_refuses_other_settings_in_folder(planar, planar_data, tmp_path):
    net = NetConfig.for_robot(planar, width=16, depth=1)
    train(planar, planar_data, tmp_path / "m", TrainConfig(epochs=1, batch_size=256), net, progress=False)
    with pytest.raises(FileFormatError, match="holds a training run with other settings or data: use another folder"):
        train(planar, planar_data, tmp_path / "m", TrainConfig(epochs=1, batch_size=128), net, progress=False)


def test_refuses_other_robots_data(panda, planar_data, tmp_path):
    with pytest.raises(RobotModelError, match="dataset .* was trained for robot 'planar2'"):
        train(panda, planar_data, tmp_path / "m", TrainConfig(epochs=1))


def test_point_split_keeps_points_apart(planar_data, planar):
    from cssdf.data.dataset import learnable
    from cssdf.net.train import point_groups, split

    x, _, _, _ = learnable(ShardDataset(planar_data), planar)
    groups = point_groups(x[:, 2:], planar.workspace_bounds[1].float())
    tr, va = split(len(x), 0.2, 0, groups)
    assert len(tr) + len(va) == len(x) and 0.1 < len(va) / len(x) < 0.3
    seen = {tuple(p) for p in x[tr, 2:].tolist()}
    virtual = tuple(planar.workspace_bounds[1].float().tolist())
    shared = [tuple(p) for p in x[va, 2:].tolist() if tuple(p) in seen and tuple(p) != virtual]
    assert not shared  # no validation point (but the virtual one) is a training point


def test_several_folders_train_as_one(planar, planar_data, tmp_path):
    both = ShardDataset([planar_data, planar_data])
    one = ShardDataset(planar_data)
    assert len(both) == 2 * len(one) and torch.equal(both.x[len(one) :], one.x)
    net = NetConfig.for_robot(planar, width=16, depth=1)
    res = train(
        planar, [planar_data, planar_data], tmp_path / "m", TrainConfig(epochs=1, batch_size=256), net, progress=False
    )
    meta = json.loads(res.checkpoint.read_text())
    assert meta["dataset"]["folder"] == [str(planar_data)] * 2 and meta["dataset"]["samples"] == 2 * len(one)
    from cssdf.net.train import dataset_sha256

    assert meta["dataset"]["sha256"] == dataset_sha256([planar_data, planar_data]) != dataset_sha256(planar_data)


def test_folders_of_different_robots_are_refused(planar_data, tmp_path):
    other = tmp_path / "other"
    other.mkdir()
    doc = json.loads((planar_data / "manifest.json").read_text())
    doc["robot"] = "panda"
    (other / "manifest.json").write_text(json.dumps(doc))
    with pytest.raises(FileFormatError, match=f"dataset {other} is for robot 'panda' .* they cannot be combined"):
        ShardDataset([planar_data, other])


def test_separate_validation_folder(planar, planar_data, tmp_path):
    """With ``val_data`` every sample of ``data`` trains and validation is the other folder, whole."""
    from cssdf.data.generate import GenerateConfig, generate
    from cssdf.data.dataset import learnable
    from cssdf.net.train import dataset_sha256

    val_dir = tmp_path / "val"
    generate(planar, val_dir, GenerateConfig(samples=500, seed=99, shard_size=500), progress=False)
    net = NetConfig.for_robot(planar, width=16, depth=1)
    res = train(
        planar,
        planar_data,
        tmp_path / "m",
        TrainConfig(epochs=1, batch_size=256),
        net,
        progress=False,
        val_data=val_dir,
    )
    xv = learnable(ShardDataset(val_dir), planar)[0]
    assert res.val.samples == len(xv)
    meta = json.loads(res.checkpoint.read_text())
    assert meta["validation_dataset"] == {"folder": [str(val_dir)], "sha256": dataset_sha256(val_dir), "samples": 500}
    # the same folder with another validation set is another run: refused, not silently resumed
    other = tmp_path / "val2"
    generate(planar, other, GenerateConfig(samples=500, seed=98, shard_size=500), progress=False)
    with pytest.raises(FileFormatError, match="other settings or data"):
        train(
            planar,
            planar_data,
            tmp_path / "m",
            TrainConfig(epochs=2, batch_size=256),
            net,
            progress=False,
            val_data=other,
        )


def test_cuda_device_without_a_gpu_is_a_typed_error():
    import torch

    from cssdf.errors import InvalidInputError
    from cssdf.net.train import TrainConfig

    if torch.cuda.is_available():
        pytest.skip("a GPU is present")
    with pytest.raises(InvalidInputError, match="no CUDA device is available"):
        TrainConfig(device="cuda")
    with pytest.raises(InvalidInputError, match="must be 'cpu' or 'cuda"):
        TrainConfig(device="tpu")
