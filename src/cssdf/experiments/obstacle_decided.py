"""Obstacle-decided configurations: free configurations near obstacles, binned by clearance, the inputs
``bench/near_obstacles.py`` times the field on and ``experiments/culling_routes.py`` measures bounds on.

Configurations uniform in the joint limits, kept where the field (against a 1e4-point subsample of the
cloud) says free (``d > 0``) and the deciding point is an obstacle point (``index >= 0``: neither
self-collision nor a joint limit decides), up to ``PER_BIN`` per clearance bin of ``BINS``.
"""

from __future__ import annotations

import torch

BINS = ((0.0, 0.1), (0.1, 0.3), (0.3, 0.6), (0.6, float("inf")))
PER_BIN = 6  # configurations per bin (each timed in turn)


def subsample(cloud: torch.Tensor, n: int, seed: int) -> torch.Tensor:
    """``n`` points of ``cloud``, drawn without replacement from ``seed``."""
    return cloud[torch.randperm(len(cloud), generator=torch.Generator().manual_seed(seed))[:n]]


def obstacle_decided(field, cloud: torch.Tensor, seed: int = 0, draws: int = 6000) -> dict[tuple, torch.Tensor]:
    """Per clearance bin, up to ``PER_BIN`` free configurations whose deciding point is an obstacle point."""
    robot = field.robot
    q = robot.sample_configurations(draws, generator=torch.Generator().manual_seed(seed))
    q = q[~torch.as_tensor(robot.self_collision(q))]
    ref = subsample(cloud, 10_000, seed)
    res = field.query(q, ref, grad=False)
    out = {}
    for lo, hi in BINS:
        keep = (res.index >= 0) & (res.distance > lo) & (res.distance <= hi)
        out[(lo, hi)] = q[keep][:PER_BIN]
    return out
