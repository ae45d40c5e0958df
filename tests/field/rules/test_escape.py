"""The escape estimate (field/rules/escape.py): its free configurations are free, so it bounds the exact d_c
from below; it is close to d_c; its direction is the value's derivative where the SQP converged; the
field answers it where a sphere holds the point, on both engines, keeps the sphere model's sign, and
bad settings are refused."""

import numpy as np
import pytest
import torch

from cssdf.errors import FileFormatError, InvalidInputError
from cssdf.field import load_field
from cssdf.field.rules.escape import ACCEPT, Escape
from cssdf.groundtruth.oracle import Oracle
from tests.field.test_certified_signs import _configurations, _fd_checked
from tests.field.helpers import near_spheres

ON = Escape(24)


def _held_pairs(field, n, seed, depth=0.05):
    """Configurations within the limits and one point per configuration that a moving sphere holds
    (up to ``depth`` m deep, never nearer its centre than a tenth of its radius)."""
    gen = torch.Generator().manual_seed(seed)
    q = _configurations(field.robot, 2 * n, gen)[:n]
    p = near_spheres(field.robot, q, gen, -depth, -2e-3)
    return q, p


def _gaps(robot, q, p):
    """float64 gaps ``(M, S_moving)`` of p to the moving spheres at ``q``."""
    sph = robot.spheres(q.double())[:, robot.sphere_body >= 0]
    return torch.linalg.vector_norm(sph[:, :, : robot.workspace_dim] - p.double()[:, None], dim=-1) - sph[:, :, -1]


@pytest.mark.parametrize("name", ["planar2", "panda"])
def test_escape_configurations_are_free_and_bound_the_exact_distance(name):
    field = load_field(name)
    q, p = _held_pairs(field, 150, seed=0, depth=0.1)
    d_c, _, _ = Oracle(field.robot).point_distance(q.double().numpy(), p.double().numpy())
    known = ~np.isnan(d_c)  # NaN: the oracle verified no free configuration (deep near the shoulder axis)
    assert known.mean() >= 0.9 and (d_c[known] < 0).all()
    exists = torch.as_tensor(
        known & (d_c > -0.999 * field.robot.cspace.cap)
    )  # else no configuration frees p (near the base)
    assert exists.sum() >= 100
    est, direction, found = field.solver(q, p, ON)
    assert found[exists].float().mean() >= 0.75  # converged SQP runs only (escape.py)
    found &= exists
    q, p, est, direction, d_c = q[found], p[found], est[found], direction[found], d_c[found.numpy()]
    assert torch.allclose(direction.norm(dim=1), torch.ones(len(q)), atol=1e-5)
    q_free = q.double() + (-est.double())[:, None] * direction.double()
    assert (_gaps(field.robot, q_free, p).amin(1) >= 0.5 * ACCEPT).all()  # free in float64 too
    est = est.double().numpy()
    assert (est <= d_c + 1e-3).all()  # a lower bound (up to the oracle's own tolerance)
    err = d_c - est
    assert np.median(err) < 1e-4 and np.mean(err) < 0.02, (np.median(err), np.mean(err))  # local minima: rare, deep


@pytest.mark.parametrize("name", ["planar2", "panda"])
def test_escape_direction_is_the_derivative(name):
    field = load_field(name)
    field.escape = ON
    q, p = _held_pairs(field, 40, seed=1, depth=0.03)
    q = q.double()
    res = field.query(q, p[:, None])
    held = res.index == 0
    assert held.float().mean() >= 0.5
    fd, g = _fd_checked(field, q[held], p[held, None], FieldQueryRows(res, held))  # h 1e-3: q is rounded to float32
    assert len(fd) >= 10
    err = np.abs(fd - g).max(1)
    assert np.allclose(fd, g, atol=3e-3), np.sort(err)[-5:]


class FieldQueryRows:
    """The rows ``keep`` of a FieldQuery, as _fd_checked reads them."""

    def __init__(self, res, keep):
        self.index, self.gradient, self.distance = res.index[keep], res.gradient[keep], res.distance[keep]


def test_field_answers_the_escape_where_a_sphere_holds_the_point():
    comp, ref = load_field("panda"), load_field("panda")
    comp.engine, ref.engine = "compiled", "torch"
    comp.escape = ref.escape = ON
    q, p = _held_pairs(comp, 200, seed=2)
    a, b = comp.query(q, p[:, None]), ref.query(q, p[:, None])
    assert (a.distance - b.distance).abs().max() <= 1e-5
    assert (a.index == b.index).all()
    assert (a.gradient - b.gradient).abs().max() <= 1e-4
    est, direction, found = comp.solver(q, p, ON)
    pair = (a.index == 0) & found
    assert pair.float().mean() >= 0.3
    assert torch.allclose(a.distance[pair], est[pair], atol=1e-6)  # the bound UB stays above it
    assert torch.allclose(a.gradient[pair], direction[pair], atol=1e-5)
    assert (a.distance < 0).all()  # the sphere model's sign
    off = load_field("panda")
    off.escape = Escape()
    assert (off.query(q, p[:, None], grad=False).distance - a.distance).abs().max() > 1e-2  # it changed answers


def test_culling_stays_exact_with_the_escape():
    field = load_field("panda")
    field.escape = ON
    gen = torch.Generator().manual_seed(3)
    q = _configurations(field.robot, 20, gen)[:10]
    cloud = torch.cat([near_spheres(field.robot, q, gen, -0.05, 0.05), torch.rand(300, 3, generator=gen) * 2 - 1])
    a, b = field.query(q, cloud, cull=True), field.query(q, cloud, cull=False)
    assert torch.equal(a.distance, b.distance) and torch.equal(a.index, b.index)


def test_bad_escape_settings_are_refused():
    assert not Escape.from_meta({}).on and Escape.from_meta({"escape": {"iterations": 6}}) == Escape(6)
    with pytest.raises(InvalidInputError, match="iterations >= 0"):
        Escape(-1)
    with pytest.raises(InvalidInputError, match="step > 0"):
        Escape(6, 0.0)
    with pytest.raises(FileFormatError, match="'escape' must map"):
        Escape.from_meta({"escape": {"iterations": 6.5}})
    with pytest.raises(FileFormatError, match="'escape' must map"):
        Escape.from_meta({"escape": {"steps": 6}})
