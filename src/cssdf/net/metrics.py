"""Evaluation metrics of a distance network on labelled samples (paper §IV ablation, plus the FNR).

- MAE (rad); gradient direction similarity = mean cosine between predicted and label gradients;
  gradient norm error = mean ``| |grad d_hat| - 1 |`` (a distance has unit gradient almost everywhere).
- Boundary band: samples with ``|d| < 0.05 rad`` (``N_B``). FPR = share of the band predicted colliding
  while free (d_hat < 0, d > 0), the paper's definition; FNR = share of the band predicted free while
  colliding (d_hat > 0, d < 0): the unsafe error. Both are normalised by ``N_B`` as in the paper.
- BSR and class ratio of the evaluated data, MAE binned by ``|d|``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch

from ..data.dataset import ShardDataset, learnable
from ..data.shards import BOUNDARY_BAND
from ..robots.robot import check_robot

MAE_BINS = (0.0, 0.05, 0.2, 0.5, 1.0, float("inf"))


@dataclass(frozen=True)
class Metrics:
    samples: int
    mae: float
    grad_similarity: float
    fpr: float
    fnr: float
    bsr: float
    class_ratio: float
    mae_by_abs_d: dict[str, float]
    max_error: float
    grad_norm_error: float = float("nan")  # mean | |g_hat| - 1 |: the eikonal property, labels have unit gradients

    def to_dict(self) -> dict:
        return asdict(self)

    def table(self) -> str:
        rows = [
            ("samples", f"{self.samples}"),
            ("MAE (rad)", f"{self.mae:.4f}"),
            ("max |error| (rad)", f"{self.max_error:.4f}"),
            ("gradient similarity", f"{self.grad_similarity:.4f}"),
            ("gradient norm error", f"{self.grad_norm_error:.4f}"),
            ("boundary FPR", f"{100 * self.fpr:.2f} %"),
            ("boundary FNR", f"{100 * self.fnr:.2f} %"),
            ("BSR", f"{100 * self.bsr:.2f} %"),
            ("class ratio (colliding)", f"{100 * self.class_ratio:.2f} %"),
        ] + [(f"MAE |d| in {k}", f"{v:.4f}") for k, v in self.mae_by_abs_d.items()]
        return "\n".join(f"{k:<28s} {v}" for k, v in rows)


def _bin_name(lo: float, hi: float) -> str:
    return f"[{lo:g}, {hi:g})" if hi != float("inf") else f"[{lo:g}, inf)"


def metrics_from_predictions(d_hat: torch.Tensor, g_hat: torch.Tensor, d: torch.Tensor, g: torch.Tensor) -> Metrics:
    """All inputs on one device; ``d_hat, d (n,)``, ``g_hat, g (n, dof)``."""
    d_hat, g_hat, d, g = (t.double() for t in (d_hat, g_hat, d, g))
    err = (d_hat - d).abs()
    cos = (g_hat * g).sum(-1) / (g_hat.norm(dim=-1) * g.norm(dim=-1)).clamp_min(1e-12)
    band = d.abs() < BOUNDARY_BAND
    n_band = max(int(band.sum()), 1)
    bins = {}
    a = d.abs()
    for lo, hi in zip(MAE_BINS[:-1], MAE_BINS[1:]):
        sel = (a >= lo) & (a < hi)
        bins[_bin_name(lo, hi)] = float(err[sel].mean()) if sel.any() else float("nan")
    return Metrics(
        samples=int(d.numel()),
        mae=float(err.mean()),
        grad_similarity=float(cos.mean()),
        fpr=float((band & (d_hat < 0) & (d > 0)).sum()) / n_band,
        fnr=float((band & (d_hat > 0) & (d < 0)).sum()) / n_band,
        bsr=float(band.double().mean()),
        class_ratio=float((d < 0).double().mean()),
        mae_by_abs_d=bins,
        max_error=float(err.max()),
        grad_norm_error=float((g_hat.norm(dim=-1) - 1.0).abs().mean()),
    )


def predict(model, x: torch.Tensor, batch: int = 16384) -> tuple[torch.Tensor, torch.Tensor]:
    """``x (n, dof + dim)`` -> ``d_hat (n,)``, ``g_hat (n, dof)`` in eval mode, batched."""
    was_training = model.training
    model.eval()
    dof = model.cfg.dof
    ds, gs = [], []
    for i in range(0, len(x), batch):
        xb = x[i : i + batch]
        d_hat, g_hat = model.distance_and_gradient(xb[:, :dof], xb[:, dof:])
        ds.append(d_hat.detach())
        gs.append(g_hat.detach())
    model.train(was_training)
    return torch.cat(ds), torch.cat(gs)


def evaluate(model, x: torch.Tensor, d: torch.Tensor, g: torch.Tensor) -> Metrics:
    d_hat, g_hat = predict(model, x)
    return metrics_from_predictions(d_hat, g_hat, d, g)


def evaluate_folder(model, folder, robot) -> Metrics:
    """Metrics on a generated dataset folder (checked to be the model's robot); samples labelled
    ``-cap`` (points inside base-fixed spheres, answered by geometry) are left out as in training."""
    ds = ShardDataset(folder)
    check_robot(ds.manifest, robot, f"dataset {folder}")
    x, d, g, _ = learnable(ds, robot)
    return evaluate(model, x, d, g)
