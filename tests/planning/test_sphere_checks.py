"""The compiled sphere-model checks: states against brute force, motions and certificates never pass a
motion that dense sampling finds colliding, primitives' distances as the Scene's."""

import numpy as np
import pytest
import torch
from scipy.spatial import cKDTree

import cssdf
from cssdf.planning.sphere_checks import SphereChecks, _primitive_distance, primitive_arrays
from cssdf.planning.verify import PROTRUSION


@pytest.fixture(scope="module")
def panda():
    return cssdf.load_robot("panda")


@pytest.fixture(scope="module")
def shelf():
    scene = cssdf.Scene.benchmark("bookshelf_small")
    return scene, scene.point_cloud(0.03)


def _gaps(robot, q, pts=None, scene=None):
    """Brute force: per state the smallest sphere gap to the obstacles and the smallest pair gap."""
    sph = robot.spheres_3d(torch.as_tensor(q)).numpy()
    moving = robot.sphere_body.numpy() >= 0
    c, r = sph[:, moving, :3], sph[:, moving, 3]
    if scene is not None:
        d = scene.sdf(c.reshape(-1, 3)).reshape(c.shape[:2])
    else:
        d = cKDTree(pts).query(c.reshape(-1, 3))[0].reshape(c.shape[:2])  # exact nearest points
    obstacle = (d - r - PROTRUSION).min(1)
    pr = robot.self_collision_pairs.numpy()
    pair = np.linalg.norm(sph[:, pr[:, 0], :3] - sph[:, pr[:, 1], :3], axis=-1) - sph[:, pr[:, 0], 3]
    pair = (pair - sph[:, pr[:, 1], 3] - 2 * PROTRUSION).min(1)
    return obstacle, pair


@pytest.mark.parametrize("obstacles", ["cloud", "scene"])
def test_states_agree_with_brute_force(panda, shelf, obstacles):
    scene, pts = shelf
    checks = SphereChecks(panda, pts if obstacles == "cloud" else None, scene if obstacles == "scene" else None)
    q = np.random.default_rng(0).uniform(panda.lower.numpy(), panda.upper.numpy(), (300, 7))
    ob, pair = _gaps(panda, q, pts.astype(np.float64), scene if obstacles == "scene" else None)
    for margin in (0.0, 0.01):
        want = (ob >= margin) & (pair >= margin)
        assert 0 < want.sum() < len(q)
        assert np.array_equal(checks.states(q, margin), want)


def test_a_free_motion_is_free_at_every_dense_sample(panda, shelf):
    scene, pts = shelf
    checks = SphereChecks(panda, pts)
    rng = np.random.default_rng(1)
    q = rng.uniform(panda.lower.numpy(), panda.upper.numpy(), (600, 7))
    q = q[checks.states(q, 0.005)]
    passed = 0
    for a, b in zip(q[0::2][:60], q[1::2][:60]):
        b = a + 0.8 * (b - a) / max(np.linalg.norm(b - a), 0.8)  # motions up to 0.8 rad
        if checks.motion(a, b, 0.005):
            passed += 1
            s = a + np.linspace(0, 1, 300)[:, None] * (b - a)
            ob, pair = _gaps(panda, s, pts.astype(np.float64))
            assert ob.min() > 0 and pair.min() > 0
            assert checks.segments_free(np.stack([a, b]))[0]  # the certificate passes it too (margin 0)
    assert passed >= 5


def test_certificate_refuses_a_colliding_segment(panda, shelf):
    scene, pts = shelf
    checks = SphereChecks(panda, None, scene)
    rng = np.random.default_rng(2)
    q = rng.uniform(panda.lower.numpy(), panda.upper.numpy(), (400, 7))
    ok = checks.states(q)
    a, bad = q[ok][0], q[~ok][0]
    assert not checks.segments_free(np.stack([a, bad]))[0]


def test_primitive_distances_match_the_scene(panda):
    scene = cssdf.Scene.benchmark("cage")
    P = primitive_arrays(scene)
    x = np.random.default_rng(3).uniform(-1, 1, (200, 3)) + [0.5, 0, 0.5]
    got = np.array([[_primitive_distance(P.kind, P.rot, P.pos, P.size, m, *p) for m in range(P.n)] for p in x])
    assert np.allclose(got.min(1), scene.sdf(x), atol=1e-9)
