import numpy as np
import pytest
import torch

from cssdf.field import load_field
from cssdf.groundtruth.everywhere import Everywhere
from cssdf.groundtruth import cspace_distance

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
    assert inside.sum() >= 50  # the region exists in this sample
    assert not (got & ~inside).any()
    assert got.sum() >= 0.8 * inside.sum(), (int(got.sum()), int(inside.sum()))
