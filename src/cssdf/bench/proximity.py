"""The per-cloud proximity structure (geometry/proximity.py) and the compiled sphere-model checks on it
(planning/sphere_checks.py), beside a brute-force sphere-point check in the same run.

Inputs: the MotionBenchMaker ``bookshelf_tall`` scene's surface cloud, subsampled (seeded) to 1e4 and
1e5 points (the 2 cm cloud holds 49 186; the 1e5 cloud is drawn from it and two copies with 5 mm jitter), and
Panda states drawn uniformly in the joint box and kept where the sphere model is free at 0 m but some
sphere is within 5 cm of a point (free states near obstacles, the planner's hard case). The brute force:
numba, every moving sphere against every point, stopping at the first point within the margin (plus
``PROTRUSION``, as the state test).
"""

from __future__ import annotations

import time

import numpy as np
import torch
from numba import njit, prange

from .._tables import markdown_table
from ..geometry.proximity import CloudProximity
from ..planning.sphere_checks import SphereChecks
from ..planning.verify import PROTRUSION
from ..robots.registry import load_robot
from ..scenes.scene import Scene


@njit(parallel=True, cache=True)
def _brute(spheres, moving, pts, margin, out):  # pragma: no cover
    for b in prange(spheres.shape[0]):
        hit = False
        for s in range(spheres.shape[1]):
            if not moving[s]:
                continue
            R = spheres[b, s, 3] + margin
            for p in range(pts.shape[0]):
                d2 = (pts[p, 0] - spheres[b, s, 0]) ** 2 + (pts[p, 1] - spheres[b, s, 1]) ** 2
                d2 += (pts[p, 2] - spheres[b, s, 2]) ** 2
                if d2 < R * R:
                    hit = True
                    break
            if hit:
                break
        out[b] = not hit


def _best(f, repeat: int = 5) -> float:
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t)
    return min(ts)


def run(states: int = 4000) -> str:
    robot = load_robot("panda")
    rng = np.random.default_rng(0)
    cloud = Scene.benchmark("bookshelf_tall").point_cloud(0.02).astype(np.float64)
    big = np.concatenate([cloud] + [cloud + rng.normal(0, 0.005, cloud.shape) for _ in range(2)])
    rows = []
    for n in (10_000, 100_000):
        src = cloud if n <= len(cloud) else big
        pts32 = src[rng.choice(len(src), n, replace=False)].astype(np.float32)
        pts = pts32.astype(np.float64)  # the brute force sees the same (float32-rounded) points
        CloudProximity(pts32)  # compiled-kernel load
        build = _best(lambda: CloudProximity(pts32))
        checks = SphereChecks(robot, pts32)
        q = rng.uniform(robot.lower.numpy(), robot.upper.numpy(), (20 * states, 7))
        near = checks.states(q, 0.0) & ~checks.states(q, 0.05)
        q = np.ascontiguousarray(q[near][:states])
        sph = robot.spheres_3d(torch.as_tensor(q)).numpy()
        moving = robot.sphere_body.numpy() >= 0
        out = np.empty(len(q), np.bool_)
        reach = 0.01 + PROTRUSION  # the state test's margin is on the gap: clearance minus PROTRUSION
        _brute(sph[:2], moving, pts, reach, out[:2])
        t_brute = _best(lambda: _brute(sph, moving, pts, reach, out), 2)
        t_batch = _best(lambda: checks.states(q, 0.01))
        agree = bool(np.array_equal(checks.states(q, 0.01), _sphere_states(checks, q, out)))
        one = q[:200]
        checks.states(one[:1], 0.01)
        t_one = _best(lambda: [checks.states(x[None], 0.01) for x in one], 2) / len(one)
        rows.append(
            [
                f"{n:,}",
                f"{1e3 * build:.2f}",
                f"{1e6 * t_batch / len(q):.2f}",
                f"{1e6 * t_one:.1f}",
                f"{1e6 * t_brute / len(q):.1f}",
                "yes" if agree else "NO",
            ]
        )
    head = ["points", "build ms", "state check us (batch)", "state check us (one call)", "brute force us", "agree"]
    return (
        "# Proximity structure: build and sphere-model state checks (Panda, 2 cores)\n\n"
        + __doc__.split("\n\n", 1)[1]
        + "\n"
        + markdown_table(head, rows)
        + "\n\nA state check at 0.01 m: limits, every moving sphere's gap to the cloud, every checked pair; "
        "'one call' includes the Python call into the compiled kernel. 'agree': the structure's answer equals "
        "the brute force's obstacle test combined with the same limit and pair tests on every state.\n"
    )


def _sphere_states(checks: SphereChecks, q: np.ndarray, brute_free: np.ndarray) -> np.ndarray:
    """The brute force's obstacle answer with the structure-free parts of the state test (limits, pairs)."""
    no_cloud = SphereChecks(checks.robot, None)
    return brute_free & no_cloud.states(q, 0.01)
