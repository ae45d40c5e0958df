"""What could cull more points near obstacles? Three bounds of the truth and one of the network, measured.

    python -m cssdf.experiments.culling_routes --out results/culling_routes.md

Inputs: the obstacle-decided Panda configurations of ``cssdf.experiments.obstacle_decided`` (shipped field,
bookshelf cloud at 5 mm, a 1e4-point subsample). A point must be evaluated when its certified lower
bound is at most the answer ``u``; the table counts such points per configuration for:
1. the global bound (the field's until it took each sphere's speed at q, docs/query.md):
   ``min_s gap_s / lip_s`` with the global speed bound ``lip_s`` (groundtruth/bounds.py);
2. the speed at q alone, ``gap_s / |J_s(q)|_2``: not certified (the speed grows away from q), the most any
   configuration-dependent speed bound could dismiss;
3. a certified local bound: along a unit-speed C-space segment the sphere's speed is at most
   ``|J_s(q)|_2 + K_s t`` with ``K_s = sqrt(sum_jk max(rho_sj, rho_sk)^2)`` (``|d col_j / dq_k| <=
   max(rho_j, rho_k)``), so touching p needs ``r`` with ``|J_s| r + K_s r^2 / 2 >= gap_s``;
4. a certified box bound: over the joint box ``q +- u`` each Jacobian column is at most the sphere's
   largest distance from that joint's axis, found by carrying a ball (centre, radius) from the sphere's
   link up the chain (a rotation by ``+-u`` about an axis at distance rho adds ``2 sin(u/2) rho``); the
   speed is at most the root of the sum of their squares;
5. the largest spectral speed of each sphere over the C-space ball of radius u around q, found by
   projected gradient ascent from 64 starts: not certified (a maximum found, at most the true one), an
   estimate of what an exact bound of the speed over that ball would give.
And interval bound propagation of the network itself over voxels of the cloud (the network's value minus
its certified lower bound over the voxel), the route that would bound the network rather than the truth.
"""

from __future__ import annotations

import argparse
import math

import numpy as np
import torch

from ..field.pretrained import load_field
from ..groundtruth.bounds import kinematic_bounds
from ..scenes.scene import Scene
from .obstacle_decided import obstacle_decided, subsample

_SILU_MIN_AT = -1.2784645  # argmin of SiLU


def _sin_interval(a: torch.Tensor, b: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    lo, hi = torch.minimum(torch.sin(a), torch.sin(b)), torch.maximum(torch.sin(a), torch.sin(b))
    peak = math.pi / 2 + 2 * math.pi * torch.floor((b - math.pi / 2) / (2 * math.pi)) >= a
    trough = -math.pi / 2 + 2 * math.pi * torch.floor((b + math.pi / 2) / (2 * math.pi)) >= a
    return torch.where(trough, -torch.ones_like(lo), lo), torch.where(peak, torch.ones_like(hi), hi)


def _affine(lo, hi, Wt, b):
    c, r = (lo + hi) / 2, (hi - lo) / 2
    zc, zr = c @ Wt + b, r @ Wt.abs()
    return zc - zr, zc + zr


def _silu(lo, hi):
    s = torch.nn.functional.silu
    floor = _SILU_MIN_AT / (1 + math.exp(-_SILU_MIN_AT))
    low = torch.where(
        (lo <= _SILU_MIN_AT) & (hi >= _SILU_MIN_AT), torch.full_like(lo, floor), torch.minimum(s(lo), s(hi))
    )
    return low, torch.maximum(s(lo), s(hi))


def max_speed_over_ball(
    robot, moving: torch.Tensor, q: torch.Tensor, r: float, starts: int = 64, steps: int = 40
) -> torch.Tensor:
    """Route 5: per moving sphere, the largest ``|J_s(q')|_2`` found over ``|q' - q| <= r`` by projected
    gradient ascent (steps of 0.05 rad) from ``starts`` points on the sphere of radius r."""
    gen = torch.Generator().manual_seed(0)
    q = q.double()
    d = torch.randn(starts, robot.dof, generator=gen, dtype=torch.float64)
    S = len(moving)
    x = (q[None] + d / d.norm(dim=1, keepdim=True) * r).repeat(S, 1)
    owner = torch.arange(S).repeat_interleave(starts)
    best = torch.zeros(S, dtype=torch.float64)
    for _ in range(steps):
        x = x.detach().requires_grad_(True)
        speed = torch.linalg.matrix_norm(robot.sphere_jacobian(x)[torch.arange(len(x)), moving[owner]], ord=2)
        best = torch.maximum(best, torch.zeros(S, dtype=torch.float64).scatter_reduce(0, owner, speed.detach(), "amax"))
        (g,) = torch.autograd.grad(speed.sum(), x)
        with torch.no_grad():
            step = x + 0.05 * g / g.norm(dim=1, keepdim=True).clamp_min(1e-12) - q
            x = q + step * (r / step.norm(dim=1, keepdim=True).clamp_min(1e-12)).clamp(max=1.0)
    return best


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    K = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


def box_speed_bound(robot, q: np.ndarray, u: float, s: int) -> float:
    """Route 4 of the module doc for sphere ``s`` over the box ``q +- u`` (float64)."""
    joints, k = robot.chain.joints, int(robot.sphere_body[s])
    c, r, arms = np.asarray(robot.sphere_local[s], float).copy(), 0.0, []
    while k >= 0:
        jk = joints[k]
        a = np.asarray(jk.axis, float)
        rho = float(np.linalg.norm(np.cross(c, a))) + r  # the ball's largest distance from joint k's axis
        arms.append(rho if jk.kind == "revolute" else 1.0)
        c, r = _rotation(a, float(q[k])) @ c, r + 2 * math.sin(min(u, math.pi) / 2) * rho
        c = jk.T_parent_joint[:3, :3] @ c + jk.T_parent_joint[:3, 3]
        k = jk.parent
    return math.sqrt(sum(x * x for x in arms))


def network_lower_bound(net, q: torch.Tensor, lo_p: torch.Tensor, hi_p: torch.Tensor) -> torch.Tensor:
    """Interval bound propagation through ``FastNet`` (SiLU) for ``q (dof,)`` over boxes ``[lo_p, hi_p] (M, 3)``."""
    dof = net.dof
    pl, pu = ((t - net.centre[dof:]) / net.half[dof:] for t in (lo_p, hi_p))
    L, U = [pl[..., None]], [pu[..., None]]
    for shift in (0.0, math.pi / 2):  # sin, then cos = sin(. + pi/2), as the encoding orders them
        for w in net.freqs.tolist():
            sl, su = _sin_interval(pl * w + shift, pu * w + shift)
            L.append(sl[..., None]), U.append(su[..., None])
    hl, hu = _silu(
        *_affine(
            torch.cat(L, -1).flatten(-2), torch.cat(U, -1).flatten(-2), net.Wp_t, net.b0 + net.q_features(q[None])[0]
        )
    )
    for Wt, b in net.blocks:
        al, au = _silu(*_affine(hl, hu, Wt, b))
        hl, hu = (hl + al, hu + au) if net.residual else (al, au)
    c, r = (hl + hu) / 2, (hu - hl) / 2
    return c @ net.w_head + net.b_head - r @ net.w_head.abs()


def run() -> str:
    field = load_field("panda")
    if field.net.act != "silu":
        raise SystemExit("the interval propagation here is written for SiLU")
    cloud = torch.as_tensor(Scene.benchmark("bookshelf_small").point_cloud(0.005))
    bins, pts = obstacle_decided(field, cloud), subsample(cloud, 10_000, 1)
    mv = field.bounds.moving
    rho = torch.as_tensor(kinematic_bounds(field.robot).rho[mv.numpy()], dtype=torch.float32)
    both = (rho[:, :, None] > 0) & (rho[:, None, :] > 0)
    K = (torch.maximum(rho[:, :, None], rho[:, None, :]) * both).square().sum((1, 2)).sqrt()
    rows = []
    for (lo, hi), configs in bins.items():
        counts = np.zeros((len(configs), 5))
        for k, q in enumerate(configs):
            u = float(field.query(q, pts).distance)
            c = field.robot.spheres_3d(q[None])[0, mv, :3]
            speed = torch.linalg.matrix_norm(field.robot.sphere_jacobian(q[None])[0, mv], ord=2)
            gap = (torch.cdist(pts, c) - field.bounds.radius).clamp_min(0)
            lb = (gap * field.bounds.inv_lip).amin(1)
            local = torch.maximum(((-speed + torch.sqrt(speed**2 + 2 * K * gap)) / K).amin(1), lb)
            box = torch.tensor(
                [box_speed_bound(field.robot, q.double().numpy(), u, int(m)) for m in mv], dtype=gap.dtype
            )
            ball_speed = max_speed_over_ball(field.robot, mv, q, u).to(gap.dtype)
            counts[k] = [
                (lb <= u).sum(),
                ((gap / speed).amin(1) <= u).sum(),
                (local <= u).sum(),
                (torch.maximum((gap / box).amin(1), lb) <= u).sum(),
                ((gap / ball_speed).amin(1) <= u).sum(),
            ]
        m = counts.mean(0)
        rows.append(
            f"| {lo:g}-{hi:g} | {len(configs)} | {m[0]:.0f} | {m[1]:.0f} ({m[0] / max(m[1], 1):.1f}x fewer) "
            f"| {m[2]:.0f} ({m[0] / max(m[2], 1):.2f}x fewer) "
            f"| {m[3]:.0f} ({m[0] / max(m[3], 1):.2f}x fewer) | {m[4]:.0f} ({m[0] / max(m[4], 1):.1f}x fewer) |"
        )
    q = bins[(0.3, 0.6)][0]
    raw = field.net.distance(field.net.q_features(q[None]), field.net.p_features(pts[:2000])[None])[0]
    ibp = []
    for h in (0.001, 0.0025, 0.005, 0.01):
        lo_b = torch.floor(pts[:2000] / h) * h
        gap = raw - network_lower_bound(field.net, q, lo_b, lo_b + h)
        ibp.append(f"| {1e3 * h:g} mm | {float(gap.median()):.3g} | {float(gap.quantile(0.9)):.3g} |")
    return "\n".join(
        [
            "# Culling routes near obstacles (Panda, bookshelf, 1e4 points)",
            "",
            "Command: `python -m cssdf.experiments.culling_routes --out results/culling_routes.md`.",
            "",
            __doc__.split("\n\n")[2],
            "",
            "A tighter bound of the true distance culls only if the field also clamps the network with it "
            "(rule 3 of docs/query.md): it then changes "
            "answers, though only toward the truth, where the network lies below a certified bound. "
            "The network's own bound would change none.",
            "",
            "Points per configuration that a bound cannot dismiss (bound <= the answer), mean over the configurations:",
            "",
            "| clearance (rad) | configs | global lip bound | speed at q only (not certified) "
            "| certified local bound | certified box bound "
            "| largest speed found over the ball (not certified) |",
            "|---|---|---|---|---|---|---|",
            *rows,
            "",
            f"`K_s` for the hand's spheres: {float(K[-1]):.2f} m/rad^2 against a global speed bound of "
            f"{float(1 / field.bounds.inv_lip[-1]):.2f} m/rad: at "
            "r ~ 0.5 rad the curvature term dominates, which is why the certified local bound gains little "
            "beyond 0.3 rad while the speed at q alone "
            "would gain 25-80x. A tighter growth term (lever arms at q instead of the global `rho`, "
            "the Jacobian's ellipsoid instead of its norm) is "
            "where the gain lies: the last column estimates how far an exact bound of the speed over the ball "
            "could go, the two "
            "certified ones reach 1-2.7x; the loss is in the growth of the lever arms over the ball "
            "(the box bound treats every joint as "
            "moving by u at once, a box sqrt(7) times wider than the ball) and in summing the columns' squares "
            "(Frobenius) where the "
            "spectral norm is the speed.",
            "",
            "Interval bound propagation of the network over voxels (one configuration of the 0.3-0.6 bin, "
            "2000 points): network value minus its certified lower bound over the point's voxel, rad:",
            "",
            "| voxel | median | 90th percentile |",
            "|---|---|---|",
            *ibp,
            "",
            "The network's interval bounds are useless at every voxel size (the answers are ~0.5 rad): "
            "through five residual SiLU blocks of width 216 "
            "the intervals grow by orders of magnitude per layer.",
            "",
        ]
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m cssdf.experiments.culling_routes", description=__doc__.splitlines()[0])
    ap.add_argument("--out")
    args = ap.parse_args(argv)
    torch.set_num_threads(2)
    text = run()
    print(text)
    if args.out:
        from pathlib import Path

        Path(args.out).write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
