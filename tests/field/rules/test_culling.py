"""rules/culling.py: the certified bounds of d_c, torch (``CullingBounds``) vs numba on the same inputs."""

import numpy as np
import torch

from cssdf.field.engines.kernel import _pose
from cssdf.field.rules.culling import (
    GAP_TOL,
    bound_nb,
    centres64_nb,
    fine_gradient_nb,
    fine_nb,
    group_speeds_nb,
    link_centres_nb,
    _top_singular,
    lower_gradient_nb,
    moving_rows_nb,
)
from cssdf.groundtruth.bounds import kinematic_bounds

from ..helpers import near_spheres
from .conftest import configurations


def _inputs(field, seed, lo=-0.05, hi=0.05):
    """Configurations of every kind, one point each within ``[lo, hi]`` m of a moving sphere's surface,
    the sphere centres and the moving spheres' speed bounds."""
    robot = field.robot
    q = configurations(robot, 120, seed)
    p = near_spheres(robot, q, torch.Generator().manual_seed(seed), lo, hi).float()
    centres = robot.spheres_3d(q)[..., : robot.workspace_dim]
    speed = field.bounds.speeds(robot.sphere_jacobian(q)[:, field.bounds.moving])
    return q, p, centres, speed


def test_fine_and_coarse_twins_agree(packed):
    field, arrays = packed
    q, p, centres, speed = _inputs(field, 0)
    M, dim, cull = len(q), field.robot.workspace_dim, arrays.culling
    ar, zero = torch.arange(M), torch.zeros(M, dtype=torch.long)
    lb, ub = field.bounds.fine(centres, p[:, None], ar, zero, speed)
    coarse = field.bounds.coarse(centres, p[:, None], speed)[:, 0]
    G = cull.group_radius.shape[0]
    for m in range(M):
        pose = _pose(q[m].numpy(), arrays.kin, cull.moving)
        cm = pose.cm
        assert np.allclose(pose.speed, speed[m].numpy(), rtol=1e-5, atol=1e-6), m
        lb_nb, _, ub_nb, _ = fine_nb(
            p[m].numpy(), cm[:, :dim], cull.radius, cull.inv_lip, pose.speed, cull.growth, cull.gap_tol
        )
        gc = link_centres_nb(cm, cull.group_of, G)
        c_nb = bound_nb(
            p[m].numpy(),
            gc[:, :dim],
            cull.group_radius,
            cull.group_inv_lip,
            group_speeds_nb(pose.speed, cull.group_of, G),
            cull.group_growth,
            cull.gap_tol,
        )[0]
        assert abs(lb_nb - lb[m]) <= 2e-6 and abs(ub_nb - ub[m]) <= 2e-6 and abs(c_nb - coarse[m]) <= 2e-6, m
        assert (lb_nb > 0) == (lb[m] > 0) and (ub_nb < 0) == (ub[m] < 0), m  # the certificates agree
    assert (lb > 0).any() and (ub < 0).any() and (coarse <= lb + 1e-6).all()  # coarse is the weaker bound


def test_shell_twins_decide_in_float64(packed):
    field, arrays = packed
    q, p, centres, speed = _inputs(field, 1, -2e-6, 2e-6)  # within GAP_TOL of a surface: float32 cannot decide
    M, dim, cull = len(q), field.robot.workspace_dim, arrays.culling
    ar, zero = torch.arange(M), torch.zeros(M, dtype=torch.long)
    lb0, ub0 = field.bounds.fine(centres, p[:, None], ar, zero, speed)
    shell = ((lb0 == 0) & (ub0 == 0)).numpy()
    assert shell.mean() > 0.2  # the rest: another sphere holds the point deeper, or none is that near
    lb, ub = field.bounds.refine(q, p[:, None], ar, zero, lb0, ub0, speed)
    for m in np.flatnonzero(shell):
        c64 = np.empty((arrays.kin.body.shape[0], 3))
        centres64_nb(q[m].numpy(), arrays.kin64, c64)
        lb_nb, _, ub_nb, _ = fine_nb(
            p[m].numpy(),
            moving_rows_nb(c64, cull.moving, dim),
            cull.radius,
            cull.inv_lip,
            speed[m].numpy(),
            cull.growth,
            0.0,
        )
        # lb is stored in float32: a sphere that barely moves gives a large LB from a tiny gap
        assert abs(lb_nb - lb[m]) <= 1e-9 + 2e-7 * abs(lb_nb) and abs(ub_nb - ub[m]) <= 1e-9, m
        assert (lb_nb > 0) == (lb[m] > 0) and (ub_nb < 0) == (ub[m] < 0), m


def test_fine_gradient_twins_agree(packed):
    field, arrays = packed
    robot = field.robot
    q, p, centres, speed = _inputs(field, 2)
    M, dim, cull = len(q), robot.workspace_dim, arrays.culling
    ar, zero = torch.arange(M), torch.zeros(M, dtype=torch.long)
    lb, ub = field.bounds.fine(centres, p[:, None], ar, zero, speed)
    checked = 0
    for upper, sel in ((False, lb > 0), (True, ub < 0)):
        rows = sel.nonzero()[:, 0]
        g = field.bounds.fine_gradient(robot, q[rows], centres[rows], p[rows], upper)
        for k, m in enumerate(rows.tolist()):
            pose = _pose(q[m].numpy(), arrays.kin, cull.moving)
            s = fine_nb(
                p[m].numpy(), pose.cm[:, :dim], cull.radius, cull.inv_lip, pose.speed, cull.growth, cull.gap_tol
            )[3 if upper else 1]
            g_nb = np.empty(robot.dof, np.float32)
            if upper:
                fine_gradient_nb(p[m].numpy(), pose.cm, s, cull.inv_lip, cull.moving, arrays.kin, pose.R, pose.t, g_nb)
            else:
                lower_gradient_nb(
                    p[m].numpy(),
                    pose.cm,
                    s,
                    cull.radius,
                    cull.inv_lip,
                    pose.speed,
                    cull.growth,
                    cull.gap_tol,
                    cull.moving,
                    arrays.kin,
                    pose.R,
                    pose.t,
                    g_nb,
                )
            assert np.allclose(g_nb, g[k].numpy(), atol=2e-4), (m, g_nb, g[k])
            checked += 1
    assert checked > M // 2
    assert cull.gap_tol == np.float32(GAP_TOL)


def test_lower_bound_gradient_matches_finite_differences(packed):
    """The LB's derivative (its speed at q depends on q) against central differences of the bound itself."""
    field, _ = packed
    robot, bounds = field.robot, field.bounds
    q, p, centres, speed = _inputs(field, 3, 0.01, 0.3)
    q = q[: len(q) // 4].double()  # within the limits
    p = p[: len(q)].double()

    def lb_of(qq):
        c = robot._centres(qq)[:, bounds.moving, : robot.workspace_dim]
        A = bounds.speeds(robot._sphere_jacobian(qq)[:, bounds.moving])
        gap = torch.linalg.vector_norm(p[:, None] - c, dim=-1) - bounds.radius.double() - GAP_TOL
        return bounds.lower(gap, bounds.inv_lip.double(), A, bounds.growth.double()).amin(-1)

    g = bounds.fine_gradient(robot, q, centres[: len(q)], p, False)
    h = 1e-6
    fd = torch.stack(
        [(lb_of(q + h * e) - lb_of(q - h * e)) / (2 * h) for e in torch.eye(robot.dof, dtype=torch.float64)], 1
    )
    lb = lb_of(q)
    local = lb > 1e-4
    assert local.sum() > len(q) // 3
    assert torch.allclose(g[local].double(), fd[local], atol=1e-5), (g[local] - fd[local]).abs().max()


def test_speed_bounds_grow_at_most_linearly(packed):
    """groundtruth/bounds.py: ``|J_s(q')|_F <= |J_s(q)|_F + growth_s |q' - q|`` and ``|J_s(q')|_2 <=
    |J_s(q)|_2 + spectral_growth_s |q' - q|`` (both ways) for every moving sphere, and the local motion
    bound is never above the global ``lip_s r`` by more than it allows."""
    field, _ = packed
    robot = field.robot
    kb = kinematic_bounds(robot)
    moving = field.bounds.moving
    gen = torch.Generator().manual_seed(4)
    q = configurations(robot, 200, 4).double()
    J = robot._sphere_jacobian(q)[:, moving]
    F0, S0 = torch.linalg.matrix_norm(J), torch.linalg.matrix_norm(J, ord=2)
    G, G2 = torch.as_tensor(kb.growth[moving]), torch.as_tensor(kb.spectral_growth[moving])
    used = 0.0
    for r in (1e-3, 0.05, 0.3, 1.0, 3.0):
        u = torch.randn(q.shape, generator=gen, dtype=torch.float64)
        J1 = robot._sphere_jacobian(q + r * u / u.norm(dim=1, keepdim=True))[:, moving]
        assert (torch.linalg.matrix_norm(J1) <= F0 + r * G + 1e-9).all(), r
        change = (torch.linalg.matrix_norm(J1, ord=2) - S0).abs()
        assert (change <= r * G2 + 1e-9).all(), r
        used = max(used, float((change / (r * G2).clamp_min(1e-12))[:, G2 > 0].max()))
    assert used > 0.1  # the spectral growth is met to within 10x somewhere: the test can see a wrong one
    assert (F0 <= torch.as_tensor(kb.lip[moving]) + 1e-9).all() and (S0 <= F0 + 1e-12).all()


def test_spectral_pair_decides_and_its_gradient_agrees(packed):
    """The spectral speed pair gives the bound for a good share of pairs (else it is dead weight), and
    where it does, the compiled gradient matches the torch autograd of the bound."""
    field, arrays = packed
    robot, bounds, cull = field.robot, field.bounds, arrays.culling
    q, p, centres, speed = _inputs(field, 6, 0.02, 0.3)
    gap = torch.linalg.vector_norm(p[:, None] - centres[:, bounds.moving], dim=-1) - bounds.radius - GAP_TOL
    g = gap.clamp_min(0)[..., None]
    local = 2 * g / (speed + torch.sqrt(speed * speed + 2 * bounds.growth * g))  # (M, S_m, 2)
    each = torch.maximum(gap.clamp_min(0) * bounds.inv_lip, local.amax(-1))
    s = each.argmin(1)
    rows = torch.arange(len(q))
    spectral = (local[rows, s, 1] > local[rows, s, 0]) & (local[rows, s, 1] > gap[rows, s] * bounds.inv_lip[s])
    assert spectral.float().mean() > 0.2, spectral.float().mean()
    sel = spectral.nonzero()[:, 0]
    ref = bounds.fine_gradient(robot, q[sel], centres[sel], p[sel], False)
    for k, m in enumerate(sel.tolist()):
        pose = _pose(q[m].numpy(), arrays.kin, cull.moving)
        g_nb = np.empty(robot.dof, np.float32)
        lower_gradient_nb(
            p[m].numpy(), pose.cm, int(s[m]), cull.radius, cull.inv_lip, pose.speed, cull.growth, cull.gap_tol,
            cull.moving, arrays.kin, pose.R, pose.t, g_nb,
        )  # fmt: skip
        assert np.allclose(g_nb, ref[k].numpy(), atol=2e-4), (m, g_nb, ref[k])


def test_lower_bound_is_certified(packed):
    """No configuration nearer than LB puts the point inside the sphere model: along rays from q (the
    direction that closes the nearest sphere's gap fastest, and random ones), the first contact found
    by a fine scan lies at least LB away."""
    field, _ = packed
    robot, bounds = field.robot, field.bounds
    gen = torch.Generator().manual_seed(5)
    q, p, centres, speed = _inputs(field, 5, 0.005, 0.4)
    q, p = q.double(), p.double()
    ar, zero = torch.arange(len(q)), torch.zeros(len(q), dtype=torch.long)
    lb, _ = bounds.fine(centres, p.float()[:, None], ar, zero, speed)
    lb = lb.double()
    dirs = [-bounds.fine_gradient(robot, q, centres, p.float(), False).double()]
    dirs += [torch.randn(q.shape, generator=gen, dtype=torch.float64) for _ in range(6)]
    steps = torch.linspace(0, 1, 401, dtype=torch.float64)
    contacts = 0
    for u in dirs:
        u = u / u.norm(dim=1, keepdim=True).clamp_min(1e-12)
        r = steps[None, :] * (4 * lb[:, None] + 0.05)  # (M, T)
        qs = (q[:, None] + r[..., None] * u[:, None]).reshape(-1, robot.dof)
        c = robot._centres(qs)[:, bounds.moving, : robot.workspace_dim].reshape(
            len(q), len(steps), -1, robot.workspace_dim
        )
        inside = (torch.linalg.vector_norm(p[:, None, None] - c, dim=-1) - bounds.radius.double() <= 0).any(
            -1
        )  # (M, T)
        hit = inside.any(1) & (lb > 0)
        first = torch.where(inside, r, torch.full_like(r, float("inf"))).amin(1)
        assert (first[hit] >= lb[hit] * (1 - 1e-6)).all(), (first[hit] - lb[hit]).min()
        contacts += int(hit.sum())
    assert contacts > len(q) // 2  # the scans do meet the point: the bound is tested, not vacuous


def test_top_singular_vectors_at_every_scale_and_at_a_repeated_value():
    """``_top_singular`` (the spectral gradient's u, v): ``|J^T u| = |J|_2`` and ``v = J^T u / |J|_2`` for
    random Jacobians from 1e-6 to 10 m/rad, and for ones whose top singular value is repeated (any vector
    of its space will do, and only such a one)."""
    rng = np.random.default_rng(7)
    cases = [rng.normal(size=(7, 3)) * scale for scale in (1e-6, 3e-5, 1e-4, 1e-2, 1.0, 10.0) for _ in range(40)]
    cases += [np.array([[1, 0, 0.5], [1, 0, -0.5], [0, 1, 0], [0, 1, 0]]), np.eye(3), np.eye(3) * 1e-5]
    for col in cases:
        col = col.astype(np.float32)
        J = len(col)
        u, v = np.zeros(3), np.zeros(J)
        _top_singular(col, np.ones(J, dtype=np.bool_), J, u, v)
        sigma = np.linalg.norm(col.astype(np.float64), 2)  # the columns' matrix: J^T, same singular values
        assert abs(np.linalg.norm(u) - 1) < 1e-9
        assert np.linalg.norm(col.astype(np.float64) @ u) >= sigma * (1 - 1e-6), (col, u)
        np.testing.assert_allclose(v, col.astype(np.float64) @ u / sigma, rtol=1e-5, atol=1e-12)
