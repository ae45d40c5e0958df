import numpy as np
import pytest

from cssdf.cli import main
from cssdf.errors import InvalidInputError
from cssdf.field import load_field
from cssdf.field.export import export, load_exported


@pytest.mark.parametrize("fmt", ["torchscript", "onnx"])
def test_export_gives_the_same_numbers(tmp_path, fmt):
    field = load_field("planar2")
    rng = np.random.default_rng(0)
    q = rng.uniform(-3, 3, (257, 2)).astype(np.float32)
    p = rng.uniform(-5, 5, (257, 2)).astype(np.float32)
    import torch

    ref = field.model(torch.as_tensor(q), torch.as_tensor(p)).detach().numpy()
    out = tmp_path / f"m.{fmt}"
    assert main(["export", "--model", "planar2", "--format", fmt, "--out", str(out)]) == 0
    got = load_exported(out, fmt)(q, p)
    assert got.shape == (257,) and np.abs(got - ref).max() < 1e-5


def test_unknown_format(tmp_path):
    with pytest.raises(InvalidInputError, match="unknown export format 'tflite': valid are torchscript, onnx"):
        export(load_field("planar2").model, tmp_path / "x", "tflite")
