"""``cssdf build``: a URDF to a shipped, evaluated field (build/pipeline.py)."""

from __future__ import annotations

import argparse
import math
import shlex
import sys

from ..errors import InvalidInputError


def parse_locks(items: list[str]) -> dict[str, float]:
    """``--lock JOINT=VALUE`` flags as ``{joint: value}``, or the typed error naming the bad one."""
    out = {}
    for kv in items:
        k, eq, v = kv.partition("=")
        try:
            value = float(v)
        except ValueError:
            value = float("nan")
        if not eq or not k or not math.isfinite(value):
            raise InvalidInputError(
                f"--lock {kv!r}: give JOINT=VALUE with a finite number, e.g. --lock panda_finger_joint1=0.02"
            )
        out[k] = value
    return out


def _build(args: argparse.Namespace) -> int:
    from ..build.config import BuildConfig  # lazy: import time of the CLI
    from ..build.pipeline import build  # lazy: import time of the CLI

    base = BuildConfig.from_yaml(args.config).to_dict() if args.config else {}
    lock = parse_locks(args.lock)
    over = {
        k: v
        for k, v in (
            ("srdf", args.srdf),
            ("spheres", args.spheres),
            ("name", args.name),
            ("budget_hours", args.budget_hours),
            ("workers", args.workers),
            ("ray", args.ray),
            ("seed", args.seed),
            ("device", args.device),
            ("width", args.width),
            ("depth", args.depth),
        )
        if v is not None
    }
    cfg = BuildConfig.from_dict(
        {**base, "robot": args.robot, "out": args.out, **({"lock": lock} if lock else {}), **over}
    )
    command = "cssdf " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    res = build(cfg, command=command, redo=args.redo)
    print(f"built {res.field_path} in {res.seconds / 60:.1f} min (all runs); report {res.report}")
    for w in res.warnings:
        print(f"warning: {w}")
    return 0


def add_build_command(sub) -> None:
    b = sub.add_parser(
        "build", help="URDF (+SRDF) -> spheres, exact data, training, an evaluated field (resumes after a kill)"
    )
    b.add_argument("robot", metavar="URDF_OR_NAME", help="a .urdf path, or a registered robot with a URDF (panda)")
    b.add_argument("--out", required=True, help="the model folder (its name is the robot's name unless --name)")
    b.add_argument("--srdf")
    b.add_argument("--spheres", help="a sphere file (default: fitted, as cssdf spherize does)")
    b.add_argument("--name")
    b.add_argument(
        "--lock", action="append", default=[], metavar="JOINT=VALUE", help="freeze a joint (needed for prismatic ones)"
    )
    b.add_argument(
        "--budget-hours", type=float, help="wall time of the whole build, every run of the folder counted (default 2)"
    )
    b.add_argument("--workers", type=int, help="CPU threads for labelling and training (default: all)")
    b.add_argument("--ray", help="label on Ray: auto (a local instance) or a cluster address HOST:PORT")
    b.add_argument("--seed", type=int)
    b.add_argument("--device", help="training device: cpu (default) or cuda")
    b.add_argument("--width", type=int, help="network width (default 216, the paper's)")
    b.add_argument("--depth", type=int, help="residual blocks (default 5)")
    b.add_argument("--config", help="YAML file of BuildConfig fields (the flags override it)")
    b.add_argument("--redo", help="run this stage and the later ones again: data | train | ship")
    b.set_defaults(func=_build)
