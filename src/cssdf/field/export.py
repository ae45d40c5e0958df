"""``cssdf export``: the trained network ``d_hat(q, p)`` for deployment outside Python/cssdf.

The exported graph is the network itself (normalisation included; batch norm in eval form): inputs
``q (M, dof)`` and ``p (M, dim)`` float32, output ``d (M,)`` in radians. The query engine's exact
rules (self term, LB correction, base-fixed points, eq. 4) are cheap geometry that the deployment
side applies itself; docs/query.md spells them out.
"""

from __future__ import annotations

import os
from pathlib import Path

import torch

from ..errors import InvalidInputError, MissingDependencyError
from ..net.model import CSSDFNet

FORMATS = ("torchscript", "onnx")


def _example(model: CSSDFNet, m: int = 8) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(0)
    return torch.rand(m, model.cfg.dof, generator=g), torch.rand(m, model.cfg.dim, generator=g)


def export(model: CSSDFNet, out: str | os.PathLike, fmt: str) -> Path:
    if fmt not in FORMATS:
        raise InvalidInputError(f"unknown export format '{fmt}': valid are {', '.join(FORMATS)}")
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    model = model.eval()
    q, p = _example(model)
    tmp = out.with_name(out.name + ".tmp")
    if fmt == "torchscript":
        import warnings

        with torch.no_grad(), warnings.catch_warnings():
            warnings.simplefilter(
                "ignore", DeprecationWarning
            )  # torch 2.13 deprecates jit; the format is still read by libtorch
            traced = torch.jit.trace(model, (q, p))
            traced.save(str(tmp))
    else:
        try:
            import onnxscript  # noqa: F401
        except ImportError as exc:
            raise MissingDependencyError("ONNX export needs the export extra: pip install 'cssdf[export]'") from exc
        m = torch.export.Dim("m")
        torch.onnx.export(
            model,
            (q, p),
            str(tmp),
            input_names=["q", "p"],
            output_names=["d"],
            dynamic_shapes={"q": {0: m}, "p": {0: m}},
            dynamo=True,
            external_data=False,
        )
    os.replace(tmp, out)
    return out


def load_exported(path: str | os.PathLike, fmt: str):
    """A callable ``(q, p) -> d`` on numpy float32 arrays, for checking an export."""
    import numpy as np

    if fmt == "torchscript":
        mod = torch.jit.load(str(path))
        return lambda q, p: mod(torch.as_tensor(q), torch.as_tensor(p)).detach().numpy()
    import onnxruntime as ort

    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    return lambda q, p: sess.run(["d"], {"q": np.asarray(q, np.float32), "p": np.asarray(p, np.float32)})[0]
