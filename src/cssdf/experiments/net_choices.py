"""Architecture choices at a fixed wall-time budget (the evidence behind the shipped models' settings).

    python -m cssdf.experiments.net_choices --data data/planar2 --minutes 3

Trains each variant for the same wall time on one CPU thread (8:2 split of the dataset, the paper's
loss) and writes validation MAE, gradient similarity and boundary FPR/FNR to
``results/net_choices.md``.
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
from pathlib import Path

import torch

from ..data.dataset import ShardDataset
from ..net.model import NetConfig
from ..data.dataset import learnable
from ..net.train import Trainer, TrainConfig
from ..robots.registry import load_robot

VARIANTS = {
    "paper (ReLU, batch norm, dropout 0.2), batch 256": ({}, {"batch_size": 256, "lr": 1e-3}),
    "no dropout, batch 256": ({"dropout": 0.0}, {"batch_size": 256, "lr": 1e-3}),
    "no dropout, no batch norm, batch 256": ({"dropout": 0.0, "batch_norm": False}, {"batch_size": 256, "lr": 1e-3}),
    "no dropout, no batch norm, batch 1024": ({"dropout": 0.0, "batch_norm": False}, {"batch_size": 1024, "lr": 2e-3}),
    "no dropout, no batch norm, SiLU, batch 1024 (shipped)": (
        {"dropout": 0.0, "batch_norm": False, "activation": "silu"},
        {"batch_size": 1024, "lr": 2e-3},
    ),
}


def run(data: str, minutes: float, out: str) -> Path:
    torch.set_num_threads(1)
    ds = ShardDataset(data)
    robot = load_robot(ds.manifest["robot"])
    x, d, g, _ = learnable(ds, robot)
    rows = []
    for name, (net_over, train_over) in VARIANTS.items():
        work = Path(tempfile.mkdtemp())
        try:
            tr = Trainer(
                x,
                d,
                g,
                NetConfig.for_robot(robot, **net_over),
                TrainConfig(epochs=10_000, max_minutes=minutes, **train_over),
                work,
                {"dataset": {"sha256": "net_choices"}},
            )
            res = tr.run(progress=False)
        finally:
            shutil.rmtree(work, ignore_errors=True)
        v = res.val
        rows.append(
            f"| {name} | {res.epochs} | {res.samples_per_s:.0f} | {v.mae:.4f} | {v.grad_similarity:.3f} "
            f"| {100 * v.fpr:.1f} | {100 * v.fnr:.1f} |"
        )
        print(rows[-1], flush=True)
    text = "\n".join(
        [
            f"# Network variants at equal wall time ({minutes:g} min, 1 CPU thread), {robot.name}, "
            f"{len(x)} samples of {data}",
            "",
            f"Command: `python -m cssdf.experiments.net_choices --data {data} --minutes {minutes:g}`",
            "",
            "| variant | epochs | samples/s | val MAE (rad) | grad sim | FPR % | FNR % |",
            "|---|---|---|---|---|---|---|",
            *rows,
            "",
        ]
    )
    path = Path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m cssdf.experiments.net_choices")
    p.add_argument("--data", default="data/planar2")
    p.add_argument("--minutes", type=float, default=3.0)
    p.add_argument("--out", default="results/net_choices.md")
    args = p.parse_args(argv)
    print(f"wrote {run(args.data, args.minutes, args.out)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
