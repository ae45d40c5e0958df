"""Inputs shared by the twin tests: each rule's torch form and its numba twin fed the same values."""

import numpy as np
import pytest
import torch

from cssdf.field import load_field
from cssdf.field.engines.compiled import CompiledQuery


@pytest.fixture(scope="package", params=["panda", "planar2"])
def packed(request):
    """A shipped field and its compiled arrays."""
    field = load_field(request.param)
    return field, CompiledQuery(field).arrays


def configurations(robot, n: int, seed: int) -> torch.Tensor:
    """Within the limits (free and self-colliding), on and beyond them: float32 ``(n, dof)``."""
    gen = torch.Generator().manual_seed(seed)
    lo, hi = robot.lower.float(), robot.upper.float()
    q = lo - 0.2 + (hi - lo + 0.4) * torch.rand(n, robot.dof, generator=gen)
    q[: n // 4] = torch.minimum(torch.maximum(q[: n // 4], lo), hi)
    face = torch.randint(robot.dof, (n // 8,), generator=gen)
    q[n // 4 : n // 4 + n // 8, :][torch.arange(n // 8), face] = lo[face]  # exactly on a lower face
    return q


def f32(t) -> np.ndarray:
    return np.ascontiguousarray(torch.as_tensor(t).numpy(), dtype=np.float32)
