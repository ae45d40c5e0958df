"""rules/first_order.py: the blend weight and the estimate, torch vs numba on the same inputs (the
engines' full agreement and finite differences: tests/field/test_first_order.py)."""

import numpy as np
import torch

from cssdf.field.engines.kernel import _pose
from cssdf.field.rules.first_order import Blend, depth_ratio, estimate, estimate_nb, weight_nb
from cssdf.robots._fk_kernels import jacobians

from ..helpers import near_spheres
from .conftest import configurations

BLEND = Blend(0.4, 0.8, 0.2, 0.4)


def test_weight_twins_agree():
    gen = torch.Generator().manual_seed(5)
    e = (torch.rand(2000, generator=gen) - 0.5) * 2
    x = (torch.rand(2000, generator=gen) - 0.3)
    w = BLEND.weight(e, x)
    params = BLEND.params()
    w_nb = np.array([weight_nb(np.float32(a), np.float32(b), params)[0] for a, b in zip(e.numpy(), x.numpy())])
    assert np.allclose(w.numpy(), w_nb, atol=1e-6)
    assert (w_nb == 1).any() and (w_nb == 0).any() and ((w_nb > 0) & (w_nb < 1)).any()
    assert weight_nb(np.float32(0.1), np.float32(0.0), Blend().params())[0] == 0  # off


def test_estimate_twins_agree(packed):
    field, arrays = packed
    robot = field.robot
    q = configurations(robot, 100, 6)
    p = near_spheres(robot, q, torch.Generator().manual_seed(6), -0.03, 0.1).float()
    moving = field.bounds.moving
    e, x = estimate(robot.sphere_jacobian(q)[:, moving], robot.spheres_3d(q)[:, moving, : robot.workspace_dim], field.bounds.radius, p)
    cull, kin = arrays.culling, arrays.kin
    for m in range(len(q)):
        pose = _pose(q[m].numpy(), kin, cull.moving)
        Jm = np.empty((len(cull.moving), robot.dof, 3), np.float32)
        jacobians(pose.cm, cull.moving, kin.moves, pose.R, pose.t, kin.axis, kin.revolute, Jm)
        e_nb, s = estimate_nb(p[m].numpy(), pose.cm[:, : robot.workspace_dim], Jm, cull.radius)
        assert abs(e_nb - e[m]) <= 1e-4 * max(1.0, abs(float(e[m]))), (m, e_nb, e[m])
        assert abs(depth_ratio(p[m].numpy(), pose.cm, s, cull.radius) - x[m]) <= 1e-4, m
