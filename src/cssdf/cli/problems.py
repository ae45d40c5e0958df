"""``cssdf problems make motionbenchmaker --scene NAME --samples N --seed S --out FILE``: a problem set
that ``cssdf experiment planning`` and ``cssdf plan --problem`` read (planning/mbm_problems.py says how
the problems are drawn). The file is written atomically once every problem is drawn; drawing is quick
(tens of ms a draw), so an interrupted run starts again."""

from __future__ import annotations

import argparse
from pathlib import Path


def _make(args: argparse.Namespace) -> int:
    from tqdm import tqdm  # import time of the CLI

    from ..field.pretrained import load_field  # lazy: import time of the CLI
    from ..planning.mbm_problems import make_mbm_problems  # lazy: import time of the CLI
    from ..scenes.motion_bench_maker import MBMConfig  # lazy: import time of the CLI
    from ..scenes.problem import write_problems  # lazy: import time of the CLI

    MBMConfig.load(args.scene)  # an unknown scene is said before the field loads
    field = load_field(args.model or "panda")
    bar = tqdm(total=args.samples, desc=f"problems {args.scene}", unit="problem")
    tick = lambda i, k: bar.update(k - bar.n)  # noqa: E731
    problems = make_mbm_problems(field, args.scene, args.samples, args.seed, progress=tick)
    bar.close()
    write_problems(problems, Path(args.out))
    print(f"wrote {len(problems)} problems to {args.out}")
    return 0


def add_problems_command(sub) -> None:
    p = sub.add_parser("problems", help="make problem sets (MotionBenchMaker's generation)")
    kinds = p.add_subparsers(dest="problems_command", required=True)
    make = kinds.add_parser("make", help="draw a problem set")
    which = make.add_subparsers(dest="kind", required=True)
    mbm = which.add_parser("motionbenchmaker", help="MotionBenchMaker's variation, IK goal queries and sensors")
    mbm.add_argument("--scene", required=True, help="a shipped scene (cssdf.scenes.benchmarks.scene_names())")
    mbm.add_argument("--samples", type=int, default=100)
    mbm.add_argument("--seed", type=int, default=0)
    mbm.add_argument("--model", help="the field whose robot and IK solve the goals (default: panda)")
    mbm.add_argument("--out", required=True, help="a JSON problem file")
    mbm.set_defaults(func=_make)
