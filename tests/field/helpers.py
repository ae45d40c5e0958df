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


def central_differences(field, q, points, steps):
    """Central differences of the field's distance at ``q (B, dof)`` (float64) for each step, all in one
    query: ``fd (len(steps), B, dof)`` and the deciding index at every perturbed configuration
    ``(len(steps), B, dof, 2)`` (a change of index within a step is a kink: no derivative there).
    ``points``: None, one shared ``(N, dim)`` cloud, or ``(B, N, dim)`` sets per configuration."""
    B, dof = q.shape
    S = len(steps)
    step = torch.tensor(steps, dtype=q.dtype)[:, None, None, None]  # (S, dof, 2, B, dof) below
    e = (
        torch.eye(dof, dtype=q.dtype)[None, :, None, None, :]
        * torch.tensor([1.0, -1.0], dtype=q.dtype)[None, None, :, None, None]
    )
    Q = (q[None, None, None] + step[..., None] * e).reshape(-1, dof)
    P = points
    if points is not None and points.ndim == 3:
        P = points[None].expand(S * dof * 2, *points.shape).reshape(-1, *points.shape[1:])
    res = field.query(Q, P, grad=False)
    d = torch.as_tensor(res.distance).reshape(S, dof, 2, B).double()
    idx = torch.as_tensor(res.index).reshape(S, dof, 2, B)
    fd = (d[:, :, 0] - d[:, :, 1]) / (2 * step.reshape(S, 1, 1))  # (S, dof, B)
    return fd.permute(0, 2, 1).numpy(), idx.permute(0, 3, 1, 2).numpy()
