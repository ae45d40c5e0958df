"""groundtruth/everywhere.py: the points that collide in every configuration (a sphere of the base or the
root link at every root angle), for the oracle and the field, and the mount's spheres (the links no joint
moves) whose points a query sets aside."""

import numpy as np
import torch

from cssdf.field import load_field
from cssdf.groundtruth import cspace_distance
from cssdf.groundtruth.everywhere import Everywhere, FixedLinkSpheres

# 3.7 cm outside every base sphere, inside a root-link sphere for every angle of joint 1 (found as
# a held-out test sample the shipped field missed: label -cap, field +0.39 before this rule)
SHOULDER_POINT = [-0.029040278866887093, 0.02436121180653572, 0.20459136366844177]


def test_root_link_point_collides_everywhere_for_oracle_and_field(panda):
    q = panda.sample_configurations(6, generator=torch.Generator().manual_seed(0)).double()
    p = torch.tensor([SHOULDER_POINT], dtype=torch.float64)
    d, _, _ = cspace_distance(panda, q, p)
    field = load_field("panda")
    cap = field.cap
    assert torch.allclose(d[:, 0], torch.full((6,), -cap, dtype=torch.float64))
    for engine in ("compiled", "torch"):
        field.engine = engine
        res = field.query(q, p)
        # the self term may itself be negative (then eq. 3 takes max(d_s, -cap) = d_s): otherwise -cap
        d_s = field.query(q).distance
        expect = torch.where(d_s < 0, d_s, torch.full_like(d_s, -cap))
        assert torch.allclose(res.distance, expect, atol=1e-5), engine
        assert torch.all(res.gradient[d_s >= 0] == 0)


def test_mask_matches_sweeping_the_root_joint(panda):
    """Brute force: p is inside some root-link or base sphere for all of 720 joint-1 angles. The mask
    asks for one sphere at every angle, so it may miss a point that several spheres cover in turn
    (a miss the network then answers), but it never claims a point that some angle clears."""
    every = Everywhere(panda, fixed_links=True)
    gen = torch.Generator().manual_seed(1)
    pts = torch.rand(4000, 3, generator=gen) * torch.tensor([0.4, 0.4, 0.5]) - torch.tensor([0.2, 0.2, 0.0])
    q = panda.home.double().repeat(720, 1)
    q[:, 0] = torch.linspace(-np.pi, np.pi, 720, dtype=torch.float64)
    sph = panda.spheres(q)  # (720, S, 4)
    keep = (panda.sphere_body <= 0).numpy()  # the base and the root link (joint 1's body)
    c, r = sph[:, keep, :3].float(), sph[0, keep, 3].float()
    inside = ((pts[:, None, None, :] - c[None]).norm(dim=-1) < r).any(-1).all(-1)  # every angle
    got = every.mask(pts[None])[0]
    assert int(inside.sum()) == 352  # of these 4000 points near the base, held at every angle
    assert not (got & ~inside).any()
    assert int(got.sum()) == 343, (int(got.sum()), int(inside.sum()))  # 9 are held by several spheres in turn


def test_set_aside_count_twins_agree(panda):
    """FixedLinkSpheres.count: the compiled count (CPU) and the torch one (any device) on the same points
    around the base (the mount's points a query sets aside)."""
    spheres = FixedLinkSpheres(panda)
    gen = torch.Generator().manual_seed(4)
    pts = (torch.rand(3, 4000, 3, generator=gen) - 0.5) * torch.tensor([0.5, 0.5, 0.4])
    n = spheres.count(pts)
    assert n == spheres._count_torch(pts) == 794  # of 3 x 4000 points in a 0.5 x 0.5 x 0.4 m box on the base
    assert spheres.count(pts[:, :0]) == 0
