"""The sphere model against the exact mesh checker on the Panda: conservativeness and false alarms."""

from __future__ import annotations

import time

import torch

from ..geometry.checker import ExactChecker
from ..robots.registry import load_robot
from .._tables import markdown_table


def run(configs: int = 20000, point_configs: int = 200, points: int = 500) -> str:
    robot = load_robot("panda")
    checker = ExactChecker(robot)
    q = robot.sample_configurations(configs, torch.Generator().manual_seed(0))
    checker.self_collision(q[:10]), robot.self_collision(q[:10])  # warm-up (compiled-kernel cache load)
    t0 = time.perf_counter()
    mesh = checker.self_collision(q)
    t_mesh = time.perf_counter() - t0
    t0 = time.perf_counter()
    sph = robot.self_collision(q)
    t_sph = time.perf_counter() - t0
    missed = int((mesh & ~sph).sum())
    false_alarm = float((sph & ~mesh).sum()) / max(1, int((~mesh).sum()))
    g = torch.Generator().manual_seed(1)
    qs = q[:point_configs]
    S = robot.spheres(qs)
    idx = torch.randint(0, robot.num_spheres, (point_configs, points), generator=g)
    c = torch.gather(S, 1, idx[..., None].expand(-1, -1, 4))
    pts = c[..., :3] + torch.randn(point_configs, points, 3, generator=g) * c[..., 3:] * 0.8
    inside_mesh = inside_both = inside_sph = 0
    for i in range(point_configs):
        m = checker.points_inside(qs[i], pts[i])
        s = (torch.linalg.vector_norm(pts[i][:, None] - S[i][None, :, :3], dim=-1) <= S[i][None, :, 3]).any(1)
        inside_mesh += int(m.sum())
        inside_both += int((m & s).sum())
        inside_sph += int(s.sum())
    rows = [
        ["self-collision", configs, int(mesh.sum()), int(sph.sum()), missed, 100 * false_alarm],
        [
            "points near the arm",
            point_configs * points,
            inside_mesh,
            inside_sph,
            inside_mesh - inside_both,
            100 * (inside_sph - inside_both) / max(1, point_configs * points - inside_mesh),
        ],
    ]
    table = markdown_table(
        [
            "check",
            "samples",
            "mesh (hull) hits",
            "sphere hits",
            "mesh hit, sphere free (must be 0)",
            "false alarms (% of mesh-free)",
        ],
        rows,
    )
    return (
        f"### Sphere model vs exact mesh checker (Panda, uniform configurations inside the limits)\n\n{table}\n\n"
        f"Timing: exact checker {1e6 * t_mesh / configs:.1f} us/configuration (pinocchio + coal), spheres "
        f"{1e6 * t_sph / configs:.2f} us/configuration.\n"
    )
