"""The Panda oracle: adversarial search for nearer contacts, gradients, shapes, bounds."""

import numpy as np
import torch

from cssdf.groundtruth import cspace_distance, self_distance
from cssdf.groundtruth.bounds import kinematic_bounds
from cssdf.groundtruth.oracle import composite, oracle_for
from cssdf.groundtruth.spatial_hash import SpatialHash
from cssdf.groundtruth.validation import adversarial_point_check


def _near_pairs(robot, M, seed):
    """Configurations and points near the arm (a sphere centre of a nearby configuration plus noise)."""
    rng = np.random.default_rng(seed)
    q = robot.sample_configurations(M, torch.Generator().manual_seed(seed)).double().numpy()
    S = robot.spheres(q + rng.normal(0, 0.3, q.shape))
    P = S[np.arange(M), rng.integers(0, robot.num_spheres, M), :3] + rng.normal(0, 0.1, (M, 3))
    return q, P


def test_adversarial_search_finds_no_nearer_contact(panda):
    q, P = _near_pairs(panda, 120, seed=11)
    rep = adversarial_point_check(oracle_for(panda), q, P, samples=2000, seed=3)
    assert (rep.d < 0).any() and (rep.d > 0).any()
    assert rep.rate(0.01) <= 0.01, rep.summary()


def test_lipschitz_bounds_hold(panda):
    """|grad h_s| <= lip[s] and |grad g_ij| <= pair_lip: the pruning is certified."""
    b = kinematic_bounds(panda)
    q = panda.sample_configurations(300, torch.Generator().manual_seed(0)).double()
    J = panda.sphere_jacobian(q)  # (B, S, 3, dof)
    assert bool((torch.linalg.matrix_norm(J, ord=2) <= torch.as_tensor(b.lip) + 1e-9).all())
    pairs = panda.self_collision_pairs
    Jd = J[:, pairs[:, 0]] - J[:, pairs[:, 1]]
    c = panda.spheres(q)[..., :3]
    n = c[:, pairs[:, 0]] - c[:, pairs[:, 1]]
    n = n / n.norm(dim=-1, keepdim=True)
    grad = torch.einsum("bpk,bpkj->bpj", n, Jd)
    assert bool((grad.norm(dim=-1) <= torch.as_tensor(b.pair_lip) + 1e-9).all())
    s = panda.spheres(panda.sample_configurations(2000)).numpy()
    moving = panda.sphere_body.numpy() >= 0  # base spheres are handled apart (always in place)
    assert (np.linalg.norm(s[..., :3] - b.root, axis=-1)[:, moving] <= b.reach[moving] + 1e-6).all()


def test_shapes_types_and_truth_gen(panda):
    q = panda.sample_configurations(3, torch.Generator().manual_seed(4)).double()
    pts = torch.tensor([[0.4, 0.1, 0.5], [0.0, 0.0, 1.2], [3.0, 3.0, 3.0]], dtype=torch.float64)
    d, g, qb = cspace_distance(panda, q, pts)
    assert d.shape == (3, 3) and g.shape == (3, 3, 7) and qb.shape == (3, 3, 7) and d.dtype == torch.float64
    ds, gs = self_distance(panda, q)
    assert torch.allclose(d[:, 2], ds)  # a point out of reach is the virtual point: self term only
    fin = d.abs() < oracle_for(panda).cap
    assert torch.allclose(g.norm(dim=-1)[fin], torch.ones(()).double())
    assert torch.allclose((q[:, None] - d[..., None] * g)[fin], qb[fin], atol=1e-9)
    dn, gn, _ = cspace_distance(panda, q[0].numpy(), pts.numpy())
    assert isinstance(dn, np.ndarray) and dn.shape == (3,)


def test_composite_decides_like_eq3():
    ds = np.array([0.5, 0.5, -0.2, -0.2, -0.1])
    dc = np.array([0.3, 0.9, 0.4, -0.5, -0.05])
    use_s = composite(ds, dc)
    assert use_s.tolist() == [False, True, True, True, False]


def test_composite_driver_equals_separate_terms(panda):
    q, P = _near_pairs(panda, 60, seed=5)
    orc = oracle_for(panda)
    d, g, qb, _ = orc.composite(q, P)
    ds, _, _ = orc.self_distance(q)
    dc, _, _ = orc.point_distance(q, P)
    ref = np.where(composite(ds, dc), ds, dc)
    assert np.allclose(d, ref, atol=1e-6)


def test_spatial_hash(panda):
    h = SpatialHash.build(panda, n_configs=3000, resolution=0.1)
    assert h.memory_bytes > 0 and h.build_seconds > 0
    p = np.array([0.3, 0.0, 0.6])
    s = 30
    cand = h.candidates(p, s)
    inside = np.linalg.norm(h.centres[:, s] - p, axis=1) < float(panda.sphere_radius[s])
    assert set(np.flatnonzero(inside)) <= set(cand.tolist())  # every configuration whose sphere holds p is filed
