"""``cssdf experiment ablation``: the paper's ablation table (data strategy x loss), ours beside theirs.

For each dataset size: three exact-labelled datasets (uniform / balanced / complete strategy, same seed)
trained with the complete loss, and the complete dataset trained with each loss variant. Every model is
scored twice: on its own 20 % validation split (what the paper reports) and on one common held-out
test set (complete strategy, exact labels, another seed), which is the fair comparison: a uniform
dataset's own split holds almost no boundary samples. Everything is resumable (datasets and training).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from pathlib import Path

from ..data.generate import GenerateConfig, generate
from ..net.loss import LossWeights
from ..net.metrics import Metrics, evaluate_folder
from ..net.train import TrainConfig, train
from ..robots.registry import load_robot

# Paper Table "Comprehensive Ablation Results": MAE, gradient similarity, FPR %, BSR %, class ratio %.
PAPER_STRATEGY = {
    "uniform": (0.1256, 0.8536, None, 0.0, 86.9),
    "balanced": (0.1029, 0.8698, None, 0.0117, 50.8505),
    "complete": (0.0754, 0.8762, None, 35.5656, 51.7351),
}
PAPER_LOSS = {
    "distance": (0.1417, 0.6645, 15.4535),
    "magnitude": (0.1369, 0.6654, 16.1909),
    "direction": (0.1231, 0.7517, 11.7244),
    "complete": (0.0754, 0.8536, 8.4167),
}
LOSS_LABEL = {
    "distance": "Only distance loss",
    "magnitude": "Distance + magnitude (eikonal)",
    "direction": "Distance + direction",
    "complete": "Complete loss",
}
STRATEGY_LABEL = {"uniform": "Uniform sampling", "balanced": "Class-balanced sampling", "complete": "Complete strategy"}


@dataclass(frozen=True)
class AblationConfig:
    robot: str = "planar2"
    sizes: tuple[int, ...] = (10_000, 100_000)
    epochs: int = 200
    workdir: str = "data/ablation"
    test_samples: int = 10_000
    seed: int = 0
    test_seed: int = 1000
    train: TrainConfig = TrainConfig()


def _dataset(robot, folder: Path, n: int, strategy: str, seed: int) -> Path:
    generate(
        robot,
        folder,
        GenerateConfig(samples=n, strategy=strategy, labels="exact", seed=seed, shard_size=min(n, 25_000)),
        progress=False,
    )
    return folder


def _run(robot, data: Path, out: Path, cfg: TrainConfig, test: Path) -> tuple[Metrics, Metrics, dict]:
    res = train(robot, data, out, cfg, progress=False, command="cssdf experiment ablation")
    return res.val, evaluate_folder(res.model, test, robot), {"epochs": res.epochs, "seconds": res.wall_s}


def _fmt(v, pct: bool = False) -> str:
    if v is None:
        return "--"
    return f"{100 * v:.2f}" if pct else f"{v:.4f}"


def _rows(name: str, val: Metrics, test: Metrics, paper: tuple) -> str:
    pm, pg, pf = paper[0], paper[1], paper[2]
    return (
        f"| {name} | {_fmt(val.mae)} | {_fmt(test.mae)} | {pm:.4f} "
        f"| {_fmt(val.grad_similarity)} | {_fmt(test.grad_similarity)} | {pg:.4f} "
        f"| {_fmt(test.fpr, True)} | {pf if pf is not None else '--'} | {_fmt(test.fnr, True)} "
        f"| {_fmt(val.bsr, True)} | {paper[3] if len(paper) > 3 else '--'} "
        f"| {_fmt(val.class_ratio, True)} | {paper[4] if len(paper) > 4 else '--'} |"
    )


HEADER = (
    "| configuration | MAE val | MAE test | MAE paper | grad sim val | grad sim test | grad sim paper "
    "| FPR test % | FPR paper % "
    "| FNR test % | BSR data % | BSR paper % | class ratio data % | class ratio paper % |\n" + "|---" * 14 + "|"
)


def run_ablation(cfg: AblationConfig, out: str | None = None, progress: bool = True) -> Path:
    robot = load_robot(cfg.robot)
    work = Path(cfg.workdir) / cfg.robot
    test = _dataset(robot, work / f"test_complete_{cfg.test_samples}", cfg.test_samples, "complete", cfg.test_seed)
    tcfg = replace(cfg.train, epochs=cfg.epochs, split="sample")  # the paper's protocol: a per-sample 8:2 split
    lines = [
        f"# Ablation: {cfg.robot}",
        "",
        "Command: `cssdf experiment ablation --robot "
        + cfg.robot
        + " --sizes "
        + " ".join(map(str, cfg.sizes))
        + f" --epochs {cfg.epochs}`",
        "",
        f"Exact labels throughout. 'val' = the model's own 20 % validation split (the paper's protocol); "
        f"'test' = one common held-out "
        f"complete-strategy exact-labelled set ({cfg.test_samples} samples, seed {cfg.test_seed}). "
        f"FPR/FNR: share of the |d| < 0.05 rad "
        "band predicted colliding while free / free while colliding. "
        "Paper numbers: its Table 'Comprehensive Ablation Results' "
        "(approximate labels, its own validation split).",
        "",
        f"Network: the paper's configuration "
        f"(`NetConfig.for_robot`: ReLU, batch norm, dropout 0.2, width 216, 5 blocks). "
        f"Training: {tcfg.to_dict()}.",
        "",
    ]
    record: dict = {}
    for n in cfg.sizes:
        lines += [f"## {n} samples (8:2 split)", "", HEADER, "| **data strategy** (complete loss) |" + " |" * 13]
        for strategy in ("uniform", "balanced", "complete"):
            data = _dataset(robot, work / f"{strategy}_{n}", n, strategy, cfg.seed)
            val, tst, info = _run(robot, data, work / "models" / f"{strategy}_{n}_complete", tcfg, test)
            record[f"{strategy}/complete/{n}"] = {"val": val.to_dict(), "test": tst.to_dict(), **info}
            lines.append(_rows(STRATEGY_LABEL[strategy], val, tst, PAPER_STRATEGY[strategy]))
            if progress:
                print(lines[-1], flush=True)
        lines.append("| **loss** (complete data) |" + " |" * 13)
        data = work / f"complete_{n}"
        for loss in ("distance", "magnitude", "direction", "complete"):
            val, tst, info = _run(
                robot,
                data,
                work / "models" / f"complete_{n}_{loss}",
                replace(tcfg, loss=LossWeights.ablation(loss)),
                test,
            )
            record[f"complete/{loss}/{n}"] = {"val": val.to_dict(), "test": tst.to_dict(), **info}
            lines.append(_rows(LOSS_LABEL[loss], val, tst, PAPER_LOSS[loss]))
            if progress:
                print(lines[-1], flush=True)
        lines.append("")
    path = Path(out or f"results/ablation_{cfg.robot}.md")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")
    path.with_suffix(".json").write_text(json.dumps(record, indent=2))
    return path
