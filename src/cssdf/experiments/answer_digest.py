"""Digest of the shipped fields' answers on a fixed set of queries: a refactor must leave it unchanged.

    python -m cssdf.experiments.answer_digest --out results/answer_digest.json
    python -m cssdf.experiments.answer_digest --check results/answer_digest.json   # exit 1 on a change

Cases: both robots x both engines x {free, colliding, outside-limit} configurations (16 each, seeded)
against clouds of every shipped scene and the first robometrics problem's (a robot on a stand; Panda,
2 cm spacing) or a seeded 2-D cloud (planar2), with the
gradient, culled; plus the self term alone. Each case records the sha256 of the float32 distance, the
gradient and the int64 index, bit for bit, and a few values to read. The oracle's labels too (both
robots, configurations within, on and beyond the limits, points near the spheres and anywhere in the
workspace): composite (eq. 3) and self term, distance, boundary configuration and status.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys

import numpy as np
import torch

from .._io import atomic_write_json
from ..field.pretrained import load_field
from ..groundtruth.oracle import Oracle
from ..robots.registry import load_robot
from ..scenes.benchmarks import scene_names
from ..scenes.problem import load_problems
from ..scenes.scene import Scene


def _configurations(field, gen: torch.Generator) -> dict[str, torch.Tensor]:
    """16 free, 16 self-colliding or point-colliding, 16 outside-limit configurations (float32)."""
    robot = field.robot
    lo, hi = robot.lower.float(), robot.upper.float()
    within = lo + (hi - lo) * torch.rand(400, robot.dof, generator=gen)
    coll = torch.as_tensor(robot.self_collision(within))
    outside = lo - 0.3 + (hi - lo + 0.6) * torch.rand(400, robot.dof, generator=gen)
    outside = outside[~torch.as_tensor(robot.within_limits(outside))]
    return {"free": within[~coll][:16], "self_colliding": within[coll][:16], "outside_limits": outside[:16]}


def _clouds(field, gen: torch.Generator) -> dict[str, torch.Tensor]:
    if field.robot.workspace_dim == 3:
        out = {name: torch.as_tensor(Scene.benchmark(name).point_cloud(0.02)) for name in scene_names()}
        out["robometrics-demo/0 (on a stand)"] = torch.as_tensor(
            load_problems("robometrics-demo")[0].scene.point_cloud(0.02)
        )
        return out
    lo, hi = field.robot.workspace_bounds
    return {"random_2d": lo.float() + (hi - lo).float() * torch.rand(400, 2, generator=gen)}


def _sha(t: torch.Tensor) -> str:
    return hashlib.sha256(np.ascontiguousarray(t.numpy()).tobytes()).hexdigest()[:16]


def digest() -> dict:
    torch.set_num_threads(2)
    out = {}
    for name in ("planar2", "panda"):
        for engine in ("compiled", "torch"):
            field = load_field(name)
            field.engine = engine
            gen = torch.Generator().manual_seed(17)
            configs, clouds = _configurations(field, gen), _clouds(field, gen)
            for kind, q in configs.items():
                for cloud_name, cloud in [("self term", None), *clouds.items()]:
                    res = field.query(q, cloud)
                    out[f"{name}/{engine}/{kind}/{cloud_name}"] = {
                        "distance": _sha(res.distance),
                        "gradient": _sha(res.gradient),
                        "index": _sha(res.index),
                        "first_distances": [round(float(v), 6) for v in res.distance[:3]],
                    }
    return out


def oracle_digest() -> dict:
    """The exact oracle's labels on a fixed set, bit for bit (its kernels share the robot's packs)."""
    import warnings

    out = {}
    for name, n in (("planar2", 60), ("panda", 24)):
        robot = load_robot(name)
        rng = np.random.default_rng(5)
        lo, hi = robot.lower.double().numpy(), robot.upper.double().numpy()
        q = lo - 0.2 + (hi - lo + 0.4) * rng.random((n, robot.dof))
        plo, phi = (t.double().numpy() for t in robot.workspace_bounds)
        p = plo + (phi - plo) * rng.random((n, robot.workspace_dim))
        home = robot.spheres(robot.home[None].double().numpy())[0, :, : robot.workspace_dim]
        p[: n // 4] = home[rng.integers(0, len(home), n // 4)] + 0.02 * rng.standard_normal(
            (n // 4, robot.workspace_dim)
        )
        oracle = Oracle(robot)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # a failed search warns; its NaN is part of the digest
            for term, values in (("composite", oracle.composite(q, p)), ("self", oracle.self_distance(q))):
                out[f"oracle/{name}/{term}"] = {
                    "arrays": [_sha(torch.as_tensor(np.ascontiguousarray(v))) for v in values],
                    "first_distances": [round(float(v), 6) for v in np.asarray(values[0])[:3]],
                }
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m cssdf.experiments.answer_digest", description=__doc__.splitlines()[0])
    ap.add_argument("--out")
    ap.add_argument("--check")
    args = ap.parse_args(argv)
    doc = {**digest(), **oracle_digest()}
    if args.out:
        atomic_write_json(args.out, doc)
        print(f"wrote {args.out}: {len(doc)} cases")
    if args.check:
        with open(args.check) as f:
            ref = json.load(f)
        changed = sorted(k for k in set(ref) | set(doc) if ref.get(k) != doc.get(k))
        for k in changed:
            print(f"changed: {k}: {ref.get(k)} -> {doc.get(k)}")
        print(f"{len(doc) - len(changed)} of {len(doc)} cases bit-identical")
        return 1 if changed else 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
