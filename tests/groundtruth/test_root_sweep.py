"""The oracle's "collides for every root angle" test (arcs of root angles covering the circle) against
a brute-force sweep of the root joint: it never claims a point that some angle clears, and it finds
every point held at all angles with a margin."""

import numpy as np
import torch

from cssdf.groundtruth._drivers import collides_everywhere
from cssdf.groundtruth.oracle import oracle_for


def test_root_sweep_matches_brute_force(panda):
    kr = oracle_for(panda).kr
    gen = np.random.default_rng(3)
    pts = gen.random((3000, 3)) * [0.3, 0.3, 0.5] - [0.15, 0.15, 0.0]
    q = panda.home.double().repeat(1440, 1)
    q[:, 0] = torch.linspace(-np.pi, np.pi, 1440, dtype=torch.float64)
    sph = panda.spheres(q).numpy()  # (1440, S, 4)
    root = panda.sphere_body.numpy() == 0
    c, r = sph[:, root, :3], sph[0, root, 3]
    depth = (r - np.linalg.norm(pts[:, None, None, :] - c[None], axis=-1)).max(-1)  # (N, angles): deepest sphere
    claimed = np.array([collides_everywhere(p, kr) for p in pts])
    assert (depth[claimed] > 0).all()  # held at every sampled angle
    sure = depth.min(1) > 1e-3  # held at every angle by 1 mm: between samples too (a sphere moves < 0.5 mm)
    assert sure.sum() >= 30 and claimed[sure].all()
