"""Point samplers shared by the field tests."""

import torch


def near_spheres(robot, q, gen, lo, hi):
    """One point per configuration at ``r + u`` (u uniform in ``[lo, hi]`` m) from a random moving sphere's
    centre, in a random direction; never nearer the centre than a tenth of its radius (there
    ``|p - c|`` has no derivative: a cone tip, and nothing built on it has one either)."""
    sph = robot.spheres(q)
    moving = (robot.sphere_body >= 0).nonzero()[:, 0]
    k = moving[torch.randint(len(moving), (len(q),), generator=gen)]
    rows = torch.arange(len(q))
    u = torch.randn(len(q), robot.workspace_dim, generator=gen)
    u = u / u.norm(dim=1, keepdim=True)
    r = sph[rows, k, -1] + lo + (hi - lo) * torch.rand(len(q), generator=gen)
    return sph[rows, k, : robot.workspace_dim] + u * r.clamp_min(0.1 * sph[rows, k, -1])[:, None]
