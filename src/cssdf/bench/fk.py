"""Batched sphere positions for the Panda: ours (compiled and torch paths) beside a pinocchio loop."""

from __future__ import annotations

import numpy as np
import torch

from .._tables import markdown_table
from ..robots._fast_spheres import sphere_kernel
from ..robots.kinematic_arrays import KinematicArrays
from ..robots.registry import load_robot
from .timing import median_time


def run(batch: int = 100_000, pin_batch: int = 5_000) -> str:
    import pinocchio as pin

    robot = load_robot("panda")
    q = robot.sample_configurations(batch, torch.Generator().manual_seed(0))
    q_grad = q.clone().requires_grad_(True)

    # warm-up matters: the first large outputs pay page faults until malloc keeps the pages mapped
    t_fast = median_time(lambda: robot.spheres(q), repeats=9, warmup=6)
    t_numpy = median_time(lambda: robot.spheres(q.numpy()), repeats=9, warmup=3)

    def no_grad_call() -> None:
        with torch.no_grad():
            robot.spheres(q_grad)

    t_no_grad = median_time(no_grad_call, repeats=9, warmup=3)
    kin = KinematicArrays.from_robot(robot, np.float32)
    qn, out = q.numpy(), np.empty((batch, robot.num_spheres, 4), np.float32)
    t_kernel = median_time(lambda: sphere_kernel(qn, kin, out), repeats=9, warmup=3)
    t_torch = median_time(lambda: robot.spheres(q_grad), repeats=5, warmup=3)

    um = robot.urdf_model
    data = um.model.createData()
    local = robot.sphere_local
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
        ["robot.spheres(q), torch float32 (public call)", batch, t_fast * 1e3, batch / t_fast / 1e6, 1.0],
        [
            "robot.spheres(q), numpy float32 (public call)",
            batch,
            t_numpy * 1e3,
            batch / t_numpy / 1e6,
            t_numpy / t_fast,
        ],
        [
            "robot.spheres(q) under torch.no_grad(), q.requires_grad",
            batch,
            t_no_grad * 1e3,
            batch / t_no_grad / 1e6,
            t_no_grad / t_fast,
        ],
        [
            "compiled kernel alone (output preallocated)",
            batch,
            t_kernel * 1e3,
            batch / t_kernel / 1e6,
            t_kernel / t_fast,
        ],
        ["cssdf torch (differentiable)", batch, t_torch * 1e3, batch / t_torch / 1e6, t_torch / t_fast],
        [
            f"pinocchio loop, FK + spheres (x{batch // pin_batch} from {pin_batch})",
            batch,
            t_pin * 1e3,
            batch / t_pin / 1e6,
            t_pin / t_fast,
        ],
        [
            f"pinocchio loop, FK only (x{batch // pin_batch} from {pin_batch})",
            batch,
            t_pin_fk * 1e3,
            batch / t_pin_fk / 1e6,
            t_pin_fk / t_fast,
        ],
    ]
    table = markdown_table(["method", "B", "time (ms)", "M configs/s", "time / public call"], rows)
    worst = max(t_fast, t_numpy, t_no_grad)
    target = "met" if batch / worst >= 2e6 else "NOT met"
    return (
        f"### Panda sphere positions ({robot.num_spheres} spheres), B = {batch}\n\n"
        "Configurations uniform in the joint box (sphere positions cost the same everywhere). Median of 9 "
        "calls after warm-up: a first call also pays page faults for its fresh 67 MB output.\n\n"
        f"{table}\n\nTarget >= 2 M configurations/s for the public call without a gradient: {target} "
        f"(slowest of its three forms {batch / worst / 1e6:.2f} M/s, "
        f"the kernel alone {batch / t_kernel / 1e6:.2f} M/s).\n"
    )
