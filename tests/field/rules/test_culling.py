"""rules/culling.py: the certified bounds of d_c, torch (``CullingBounds``) vs numba on the same inputs."""

import numpy as np
import torch

from cssdf.field.engines.kernel import _pose
from cssdf.field.rules.culling import GAP_TOL, bound_nb, centres64_nb, fine_gradient_nb, fine_nb, link_centres_nb, moving_rows_nb

from ..helpers import near_spheres
from .conftest import configurations


def _inputs(field, seed, lo=-0.05, hi=0.05):
    """Configurations of every kind, one point each within ``[lo, hi]`` m of a moving sphere's surface."""
    robot = field.robot
    q = configurations(robot, 120, seed)
    p = near_spheres(robot, q, torch.Generator().manual_seed(seed), lo, hi).float()
    centres = robot.spheres_3d(q)[..., : robot.workspace_dim]
    return q, p, centres


def test_fine_and_coarse_twins_agree(packed):
    field, arrays = packed
    q, p, centres = _inputs(field, 0)
    M, dim, cull = len(q), field.robot.workspace_dim, arrays.culling
    ar, zero = torch.arange(M), torch.zeros(M, dtype=torch.long)
    lb, ub = field.bounds.fine(centres, p[:, None], ar, zero)
    coarse = field.bounds.coarse(centres, p[:, None])[:, 0]
    for m in range(M):
        cm = _pose(q[m].numpy(), arrays.kin, cull.moving).cm
        lb_nb, _, ub_nb, _ = fine_nb(p[m].numpy(), cm[:, :dim], cull.radius, cull.inv_lip, cull.gap_tol)
        gc = link_centres_nb(cm, cull.group_of, cull.group_radius.shape[0])
        c_nb = bound_nb(p[m].numpy(), gc[:, :dim], cull.group_radius, cull.group_inv_lip, cull.gap_tol)[0]
        assert abs(lb_nb - lb[m]) <= 2e-6 and abs(ub_nb - ub[m]) <= 2e-6 and abs(c_nb - coarse[m]) <= 2e-6, m
        assert (lb_nb > 0) == (lb[m] > 0) and (ub_nb < 0) == (ub[m] < 0), m  # the certificates agree
    assert (lb > 0).any() and (ub < 0).any() and (coarse <= lb + 1e-6).all()  # coarse is the weaker bound


def test_shell_twins_decide_in_float64(packed):
    field, arrays = packed
    q, p, centres = _inputs(field, 1, -2e-6, 2e-6)  # within GAP_TOL of a surface: float32 cannot decide
    M, dim, cull = len(q), field.robot.workspace_dim, arrays.culling
    ar, zero = torch.arange(M), torch.zeros(M, dtype=torch.long)
    lb0, ub0 = field.bounds.fine(centres, p[:, None], ar, zero)
    shell = ((lb0 == 0) & (ub0 == 0)).numpy()
    assert shell.mean() > 0.2  # the rest: another sphere holds the point deeper, or none is that near
    lb, ub = field.bounds.refine(q, p[:, None], ar, zero, lb0, ub0)
    for m in np.flatnonzero(shell):
        c64 = np.empty((arrays.kin.body.shape[0], 3))
        centres64_nb(q[m].numpy(), arrays.kin64, c64)
        lb_nb, _, ub_nb, _ = fine_nb(p[m].numpy(), moving_rows_nb(c64, cull.moving, dim), cull.radius, cull.inv_lip, 0.0)
        assert abs(lb_nb - lb[m]) <= 1e-9 and abs(ub_nb - ub[m]) <= 1e-9, m
        assert (lb_nb > 0) == (lb[m] > 0) and (ub_nb < 0) == (ub[m] < 0), m


def test_fine_gradient_twins_agree(packed):
    field, arrays = packed
    robot = field.robot
    q, p, centres = _inputs(field, 2)
    M, dim, cull = len(q), robot.workspace_dim, arrays.culling
    ar, zero = torch.arange(M), torch.zeros(M, dtype=torch.long)
    lb, ub = field.bounds.fine(centres, p[:, None], ar, zero)
    checked = 0
    for upper, sel in ((False, lb > 0), (True, ub < 0)):
        rows = sel.nonzero()[:, 0]
        g = field.bounds.fine_gradient(robot, q[rows], centres[rows], p[rows], upper)
        for k, m in enumerate(rows.tolist()):
            pose = _pose(q[m].numpy(), arrays.kin, cull.moving)
            s = fine_nb(p[m].numpy(), pose.cm[:, :dim], cull.radius, cull.inv_lip, cull.gap_tol)[3 if upper else 1]
            g_nb = np.empty(robot.dof, np.float32)
            fine_gradient_nb(p[m].numpy(), pose.cm, s, cull.inv_lip, cull.moving, arrays.kin, pose.R, pose.t, g_nb)
            assert np.allclose(g_nb, g[k].numpy(), atol=2e-4), (m, g_nb, g[k])
            checked += 1
    assert checked > M // 2
    assert cull.gap_tol == np.float32(GAP_TOL)
