import json

import pytest
import torch

from cssdf.errors import FileFormatError, MissingFileError, RobotModelError
from cssdf.net import CSSDFNet, NetConfig, load_checkpoint, save_checkpoint


@pytest.fixture()
def saved(tmp_path, planar):
    torch.manual_seed(0)
    model = CSSDFNet(NetConfig.for_robot(planar, width=32, depth=2)).eval()
    meta = {"robot": planar.name, "spheres_sha256": planar.description.spheres_sha256}
    return model, save_checkpoint(tmp_path / "m" / "model.json", model, meta)


def test_round_trip(saved, planar):
    model, path = saved
    loaded, meta = load_checkpoint(path.parent, robot=planar)
    q, p = torch.rand(5, 2), torch.rand(5, 2)
    assert torch.equal(model(q, p), loaded(q, p))
    assert meta["net"]["width"] == 32 and not path.with_suffix(".safetensors").read_bytes().startswith(
        b"\x80"
    )  # no pickle


def test_other_robot_is_refused(saved, panda):
    with pytest.raises(RobotModelError, match="was trained for robot 'planar2' .* not for 'panda'"):
        load_checkpoint(saved[1], robot=panda)


def test_corrupt_weights(saved):
    w = saved[1].with_suffix(".safetensors")
    w.write_bytes(w.read_bytes()[:-10] + b"0123456789")
    with pytest.raises(FileFormatError, match="are corrupt \\(sha256 differs from its JSON\\)"):
        load_checkpoint(saved[1])


def test_corrupt_json_and_missing(saved, tmp_path):
    saved[1].write_text("{not json")
    with pytest.raises(FileFormatError, match="is not valid JSON"):
        load_checkpoint(saved[1])
    with pytest.raises(MissingFileError, match="not found"):
        load_checkpoint(tmp_path / "nothing" / "model.json")


def test_architecture_mismatch(saved):
    doc = json.loads(saved[1].read_text())
    doc["net"]["width"] = 16
    saved[1].write_text(json.dumps(doc))
    with pytest.raises(FileFormatError, match="weights do not match the architecture"):
        load_checkpoint(saved[1])
