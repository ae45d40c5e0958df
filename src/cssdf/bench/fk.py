"""Batched sphere positions for the Panda: ours (compiled and torch paths) beside a pinocchio loop."""

from __future__ import annotations

import numpy as np
import torch

from ..robots.registry import load_robot
from .timing import markdown_table, median_time


def run(batch: int = 100_000, pin_batch: int = 5_000) -> str:
    import pinocchio as pin

    robot = load_robot("panda")
    q = robot.sample_configurations(batch, torch.Generator().manual_seed(0))
    q_grad = q.clone().requires_grad_(True)

    # warm-up matters: the first large outputs pay page faults until malloc keeps the pages mapped
    t_fast = median_time(lambda: robot.spheres(q), repeats=9, warmup=6)
    t_torch = median_time(lambda: robot.spheres(q_grad), repeats=5, warmup=3)

    um = robot.urdf_model
    data = um.model.createData()
    local = robot._sphere_local
    bodies = robot.sphere_body.numpy() + 1
    qn = q[:pin_batch].double().numpy()

    def pin_loop() -> None:  # FK per configuration, then all spheres in one vectorised product
        for qi in qn:
            pin.forwardKinematics(um.model, data, qi)
            R = np.stack([M.rotation for M in data.oMi])
            t = np.stack([M.translation for M in data.oMi])
            np.einsum("sij,sj->si", R[bodies], local) + t[bodies]

    def pin_fk_only() -> None:
        for qi in qn:
            pin.forwardKinematics(um.model, data, qi)

    t_pin = median_time(pin_loop, repeats=3, warmup=1) * batch / pin_batch
    t_pin_fk = median_time(pin_fk_only, repeats=3, warmup=1) * batch / pin_batch
    rows = [
        ["cssdf compiled (no grad)", batch, t_fast * 1e3, batch / t_fast / 1e6, 1.0],
        ["cssdf torch (differentiable)", batch, t_torch * 1e3, batch / t_torch / 1e6, t_torch / t_fast],
        [f"pinocchio loop, FK + spheres (x{batch // pin_batch} from {pin_batch})", batch, t_pin * 1e3, batch / t_pin / 1e6, t_pin / t_fast],
        [f"pinocchio loop, FK only (x{batch // pin_batch} from {pin_batch})", batch, t_pin_fk * 1e3, batch / t_pin_fk / 1e6, t_pin_fk / t_fast],
    ]
    table = markdown_table(["method", "B", "time (ms)", "M configs/s", "time / ours"], rows)
    target = "met" if batch / t_fast >= 2e6 else "NOT met"
    return (
        f"### Panda sphere positions ({robot.num_spheres} spheres), B = {batch}\n\n{table}\n\n"
        f"Target >= 2 M configurations/s: {target} ({batch / t_fast / 1e6:.2f} M/s).\n"
    )
