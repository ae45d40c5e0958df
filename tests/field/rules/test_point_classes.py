"""rules/point_classes.py: outside the workspace / colliding everywhere, torch vs numba."""

import numpy as np
import pytest
import torch

from cssdf.field.rules.point_classes import EVALUATE, EVERYWHERE, OUTSIDE, PointClasses, classify_nb

from .conftest import f32


@pytest.mark.parametrize("fixed_links", [False, True])
def test_classes_twins_agree(packed, fixed_links):
    field, _ = packed
    robot = field.robot
    pc = PointClasses(robot, fixed_links=fixed_links)
    gen = torch.Generator().manual_seed(2)
    lo, hi = (t.float() for t in robot.workspace_bounds)
    pts = lo - 0.1 + (hi - lo + 0.2) * torch.rand(3000, robot.workspace_dim, generator=gen)
    home = robot.spheres(robot.home[None])[0, :, : robot.workspace_dim]
    pts[:1000] = home[torch.randint(len(home), (1000,), generator=gen)] + 0.05 * torch.randn(
        1000, robot.workspace_dim, generator=gen
    )
    outside, everywhere = (m[0].numpy() for m in pc.masks(pts[None]))
    cls = np.empty(len(pts), np.int8)
    todo = classify_nb(f32(pts), pc.arrays(), cls)
    assert np.array_equal(cls == OUTSIDE, outside)
    assert np.array_equal(cls == EVERYWHERE, everywhere & ~outside)  # outside takes precedence
    assert todo == int((cls == EVALUATE).sum()) and outside.any() and (cls == EVALUATE).any()
    if robot.name == "panda":
        assert everywhere.any()
