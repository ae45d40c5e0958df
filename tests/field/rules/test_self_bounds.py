"""rules/self_bounds.py: the self term's certified interval and its ends' gradients, torch vs numba
(the kernel's ``_self_term`` step, float64 shell and clip rule included)."""

import numpy as np
import torch

from cssdf.field.engines.kernel import _pose, _self_term
from cssdf.field.rules.self_bounds import BOX, FACE, NONE, PAIR, gradient_nb

from .conftest import configurations


def _kernel_self_term(field, arrays, q):
    """The compiled engine's self-term step for one configuration: its ``Pose`` and ``SelfTerm``."""
    pose = _pose(q.numpy(), arrays.kin, arrays.culling.moving)
    st, _ = _self_term(
        q.numpy(), pose, arrays, np.float32(0.0), field.robot.workspace_dim, field.cap, arrays.culling.gap_tol
    )
    return pose, st


def _torch_interval(field, n: int, seed: int):
    """Configurations of every kind, their sphere centres and the torch interval ``lo, hi``."""
    q = configurations(field.robot, n, seed)
    centres = field.robot.spheres_3d(q)[..., : field.robot.workspace_dim]
    return q, centres, *field.self_bounds.interval(q, centres)


def test_interval_twins_agree(packed):
    field, arrays = packed
    robot = field.robot
    q, _, lo, hi = _torch_interval(field, 400, 3)
    kinds = set()
    for m in range(len(q)):
        _, st = _kernel_self_term(field, arrays, q[m])
        assert abs(st.lo - lo[m]) <= 2e-6 and abs(st.hi - hi[m]) <= 2e-6, (m, st, lo[m], hi[m])
        assert (st.hi < 0) == (hi[m] < 0) and (st.lo > 0) == (lo[m] > 0), m  # the certified signs agree
        kinds |= {int(st.ends[0]), int(st.ends[1])}
    assert {FACE, BOX} <= kinds and (PAIR in kinds or robot.name == "planar2") and NONE in kinds


def test_end_gradient_twins_agree(packed):
    field, arrays = packed
    robot = field.robot
    q, centres, lo, hi = _torch_interval(field, 200, 4)
    for end, value in ((0, lo), (1, hi)):
        ok = value > -field.cap  # an end at -cap (no bound) has no gradient
        g = field.self_bounds.gradient(robot, q[ok], centres[ok], value[ok])
        for k, m in enumerate(ok.nonzero()[:, 0].tolist()):
            pose, st = _kernel_self_term(field, arrays, q[m])
            if end == 0 and st.lo == st.hi:
                continue  # clip(q) free: both ends are the box distance (the torch gradient picks hi)
            g_nb = np.empty(robot.dof, np.float32)
            gradient_nb(
                q[m].numpy(),
                pose.R,
                pose.t,
                arrays.kin,
                arrays.self_bounds,
                robot.workspace_dim,
                st.ends[end],
                st.ends[2 + end],
                g_nb,
            )
            assert np.allclose(g_nb, g[k].numpy(), atol=2e-4), (m, end, st.ends, g_nb, g[k])


def test_face_encoding_is_shared(packed):
    """Nearest face ``2 * joint + side`` in both forms: q just inside the upper limit of the last joint."""
    field, arrays = packed
    robot = field.robot
    q = ((robot.lower + robot.upper) / 2).float()[None].clone()
    q[0, -1] = robot.upper[-1].float() - 1e-3
    centres = robot.spheres_3d(q)[..., : robot.workspace_dim]
    g = field.self_bounds.gradient(robot, q, centres, field.self_bounds.interval(q, centres)[1])
    _, st = _kernel_self_term(field, arrays, q[0])
    if st.ends[1] == FACE:
        assert st.ends[3] == 2 * (robot.dof - 1) + 1
        assert torch.equal(g[0], -torch.nn.functional.one_hot(torch.tensor(robot.dof - 1), robot.dof).float())
