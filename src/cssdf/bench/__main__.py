"""``python -m cssdf.bench`` (``make bench``): every benchmark, printed and written to ``results/``."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import torch

from . import checker, data, fk, latency, mpc_rate, near_obstacles, pointwise, proximity, ray_generate, spheres
from .timing import machine_line

BENCHMARKS = {
    "fk": fk.run,
    "spheres": spheres.run,
    "checker": checker.run,
    "data": data.run,
    "latency": latency.run,
    "near_obstacles": near_obstacles.run,
    "pointwise": pointwise.run,
    "ray": ray_generate.run,
    "mpc": mpc_rate.run,
    "proximity": proximity.run,
}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m cssdf.bench")
    p.add_argument("names", nargs="*", default=list(BENCHMARKS), help=f"subset of {list(BENCHMARKS)}")
    p.add_argument("--out", default="results")
    args = p.parse_args(argv)
    torch.set_num_threads(int(os.environ.get("CSSDF_THREADS", "2")))
    unknown = [n for n in args.names if n not in BENCHMARKS]
    if unknown:
        p.error(f"unknown benchmark {', '.join(unknown)}; valid: {', '.join(BENCHMARKS)}")
    out = Path(args.out)
    for name in args.names:
        text = f"<!-- made by: make bench (python -m cssdf.bench {name}) on {machine_line()} -->\n" + BENCHMARKS[name]()
        print(text)
        out.mkdir(parents=True, exist_ok=True)  # only once a table exists: a failed run leaves no empty folder
        fname = "latency.md" if name == "latency" else f"bench_{name}.md"  # the issue names results/latency.md
        tmp = out / f"{fname}.tmp"
        tmp.write_text(text)
        os.replace(tmp, out / fname)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
