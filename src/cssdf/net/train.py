"""Training (paper §III-B): AdamW, ReduceLROnPlateau and early stopping on a validation metric
(MAE by default), 8:2 split.

Resumable: after every epoch the full state (weights, optimiser, scheduler, counters) is written
atomically to ``state.safetensors`` + ``state.json`` in the output folder; the best weights so far go
to ``model.safetensors`` + ``model.json``. Each epoch's shuffling and dropout draw from seeds derived
from (seed, epoch), so a killed run that resumes reproduces the uninterrupted one bit for bit.
Stopping criteria (``epochs``, ``max_minutes``) and ``device`` may change between runs; anything else may not.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import torch

from ..errors import FileFormatError, InvalidInputError
from .._config import check_keys
from .._io import atomic_write_json, read_json, read_yaml_mapping
from ..data.dataset import ShardDataset, dataset_folders, learnable
from ..robots.robot import check_robot
from .checkpoint import load_checkpoint, load_tensors, save_checkpoint, save_tensors
from .loss import LossWeights, loss_terms, total_loss
from .metrics import Metrics, evaluate
from .model import CSSDFNet, NetConfig

_STOPPING = ("epochs", "max_minutes", "device")  # may change between runs of one folder


@dataclass(frozen=True)
class TrainConfig:
    epochs: int = 200
    batch_size: int = 1024
    lr: float = 1e-3
    weight_decay: float = 1e-4
    plateau_factor: float = 0.5
    plateau_patience: int = 5
    min_lr: float = 1e-6
    early_stop_patience: int = 20
    val_fraction: float = 0.2
    seed: int = 0
    loss: LossWeights = LossWeights()
    max_minutes: float | None = None  # wall-time budget of this run (stops cleanly, resumable)
    monitor: str = "mae"  # validation metric for the best model, the scheduler and early stopping: "mae" | "loss"
    init_from: str | None = (
        None  # start from these weights (a checkpoint JSON/folder or a state.json) instead of random
    )
    split: str = "point"  # "point": validation points p never seen in training; "sample": the paper's per-sample split
    device: str = "cpu"  # where the batches run ("cuda" on a GPU); checkpoints are written from the CPU either way

    def __post_init__(self) -> None:
        if self.epochs < 1 or self.batch_size < 2 or self.lr <= 0 or not 0.0 < self.val_fraction < 1.0:
            raise InvalidInputError("TrainConfig: epochs >= 1, batch_size >= 2, lr > 0, 0 < val_fraction < 1 required")
        if self.split not in ("point", "sample"):
            raise InvalidInputError(f"TrainConfig.split must be 'point' or 'sample', got '{self.split}'")
        if self.monitor not in ("mae", "loss"):
            raise InvalidInputError(f"TrainConfig.monitor must be 'mae' or 'loss', got '{self.monitor}'")
        if self.device != "cpu":
            if not (self.device == "cuda" or self.device.startswith("cuda:")):
                raise InvalidInputError(f"TrainConfig.device must be 'cpu' or 'cuda[:N]', got '{self.device}'")
            if not torch.cuda.is_available():
                raise InvalidInputError(
                    f"TrainConfig.device '{self.device}': no CUDA device is available "
                    "(torch.cuda.is_available() is False)"
                )

    @classmethod
    def from_dict(cls, doc: dict) -> "TrainConfig":
        check_keys(cls, doc)
        doc = dict(doc)
        if isinstance(doc.get("loss"), dict):
            doc["loss"] = LossWeights(**doc["loss"])
        return cls(**doc)

    @classmethod
    def from_yaml(cls, path: str | os.PathLike) -> "TrainConfig":
        return cls.from_dict(read_yaml_mapping(path, "training config"))

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class TrainResult:
    model: CSSDFNet
    checkpoint: Path
    epochs: int
    wall_s: float
    samples_per_s: float
    val: Metrics
    stopped: str  # "early-stop" | "epochs" | "time" | "min-lr"


def split(
    n: int, val_fraction: float, seed: int, groups: torch.Tensor | None = None
) -> tuple[torch.Tensor, torch.Tensor]:
    """Train/validation indices. With ``groups (n,)`` whole groups go to one side: samples share their
    point p in groups of 16 (the generator's design), so a per-sample split validates on points the
    network trained on and overstates how it generalises to a new scene (measured: Panda validation
    MAE 0.037 rad per-sample vs 0.061 on a held-out set of new points)."""
    g = torch.Generator().manual_seed(seed)
    if groups is None:
        perm = torch.randperm(n, generator=g)
        n_val = max(1, int(round(n * val_fraction)))
        return perm[n_val:], perm[:n_val]
    n_groups = int(groups.max()) + 1
    val_groups = torch.zeros(n_groups, dtype=torch.bool)
    val_groups[torch.randperm(n_groups, generator=g)[: max(1, int(round(n_groups * val_fraction)))]] = True
    is_val = val_groups[groups]
    return torch.nonzero(~is_val)[:, 0], torch.nonzero(is_val)[:, 0]


def point_groups(p: torch.Tensor, virtual: torch.Tensor) -> torch.Tensor:
    """``(n,)`` group ids: samples sharing a point share a group; virtual-point samples (the upper
    corner of the workspace bounds, one fifth of the data) are each their own group."""
    ids = torch.unique(p, dim=0, return_inverse=True)[1]
    is_virtual = (p == virtual).all(1)
    ids[is_virtual] = int(ids.max()) + 1 + torch.arange(int(is_virtual.sum()))
    return ids


def _optimiser_tensors(opt: torch.optim.Optimizer) -> tuple[dict[str, torch.Tensor], dict]:
    sd = opt.state_dict()
    tensors = {f"opt.{i}.{k}": v for i, st in sd["state"].items() for k, v in st.items()}
    return tensors, {
        "param_groups": sd["param_groups"],
        "state_keys": {str(i): list(st) for i, st in sd["state"].items()},
    }


def _restore_optimiser(opt: torch.optim.Optimizer, tensors: dict[str, torch.Tensor], doc: dict) -> None:
    state = {int(i): {k: tensors[f"opt.{i}.{k}"] for k in keys} for i, keys in doc["state_keys"].items()}
    opt.load_state_dict({"state": state, "param_groups": doc["param_groups"]})


def _comparable(cfg: TrainConfig) -> dict:
    return _jsonable({k: v for k, v in cfg.to_dict().items() if k not in _STOPPING})


def _jsonable(doc: dict) -> dict:
    return json.loads(json.dumps(doc))  # tuples -> lists, as they come back from disk


class Trainer:
    """Holds the data split, model, optimiser and scheduler of one training folder."""

    def __init__(
        self,
        x: torch.Tensor,
        d: torch.Tensor,
        g: torch.Tensor,
        net: NetConfig,
        cfg: TrainConfig,
        out: str | os.PathLike,
        meta: dict,
        val: tuple[torch.Tensor, torch.Tensor, torch.Tensor] | None = None,
    ) -> None:
        """``val``: a separate validation set ``(x, d, grad)``; all of ``x`` then trains (no split)."""
        if x.ndim != 2 or x.shape[1] != net.dof + net.dim or d.shape != (len(x),) or g.shape != (len(x), net.dof):
            raise InvalidInputError(
                f"training data: x (n, {net.dof + net.dim}), d (n,), grad (n, {net.dof}) required, "
                f"got {tuple(x.shape)}, {tuple(d.shape)}, {tuple(g.shape)}"
            )
        self.net, self.cfg, self.out, self.meta = net, cfg, Path(out), meta
        self.out.mkdir(parents=True, exist_ok=True)
        if val is None:
            groups = (
                point_groups(x[:, net.dof :], torch.tensor(net.p_upper, dtype=x.dtype))
                if cfg.split == "point"
                else None
            )
            tr, va = split(len(x), cfg.val_fraction, cfg.seed, groups)
            self.x_tr, self.d_tr, self.g_tr = x[tr], d[tr], g[tr]
            self.x_va, self.d_va, self.g_va = x[va], d[va], g[va]
        else:
            if val[0].ndim != 2 or val[0].shape[1] != x.shape[1] or len(val[0]) == 0:
                raise InvalidInputError(
                    f"validation data: x (n >= 1, {x.shape[1]}) required, got {tuple(val[0].shape)}"
                )
            self.x_tr, self.d_tr, self.g_tr = x, d, g
            self.x_va, self.d_va, self.g_va = val
        torch.manual_seed(cfg.seed)
        self.model = CSSDFNet(net)
        self.opt = torch.optim.AdamW(self.model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
        self.sched = torch.optim.lr_scheduler.ReduceLROnPlateau(
            self.opt, factor=cfg.plateau_factor, patience=cfg.plateau_patience, min_lr=cfg.min_lr
        )
        self.epoch, self.best, self.bad_epochs, self.history, self.seconds = 0, float("inf"), 0, [], 0.0
        if cfg.init_from and not (self.out / "state.json").exists():
            self._init_weights(Path(cfg.init_from))
        self._resume()
        self._to_device(torch.device(cfg.device))

    def _to_device(self, device: torch.device) -> None:
        if device.type == "cpu":
            return
        self.model.to(device)
        for st in self.opt.state.values():  # a resumed optimiser's moments were loaded on the CPU
            for k, v in st.items():
                if torch.is_tensor(v) and k != "step":
                    st[k] = v.to(device)
        for name in ("x_tr", "d_tr", "g_tr", "x_va", "d_va", "g_va"):
            setattr(self, name, getattr(self, name).to(device))

    def _init_weights(self, path: Path) -> None:
        """Warm start (e.g. from a run stopped by a criterion that was later changed)."""
        if path.name == "state.json" or (
            path.is_dir() and (path / "state.json").exists() and not (path / "model.json").exists()
        ):
            jpath = path if path.name == "state.json" else path / "state.json"
            doc = read_json(jpath)
            if doc.get("net") != _jsonable(self.net.to_dict()):
                raise FileFormatError(f"{jpath}: another architecture, cannot start from it")
            t = load_tensors(jpath.with_suffix(".safetensors"), doc["sha256"])
            self.model.load_state_dict({k[6:]: v for k, v in t.items() if k.startswith("model.")})
        else:
            model, _ = load_checkpoint(path)
            self.model.load_state_dict(model.state_dict())

    # ------------------------------------------------------------- state on disk
    def _resume(self) -> None:
        jpath = self.out / "state.json"
        if not jpath.exists():
            return
        doc = read_json(jpath)
        if (
            doc.get("net") != _jsonable(self.net.to_dict())
            or doc.get("train") != _comparable(self.cfg)
            or doc.get("data_sha256") != self.meta.get("dataset", {}).get("sha256")
        ):
            raise FileFormatError(f"{self.out} holds a training run with other settings or data: use another folder")
        tensors = load_tensors(self.out / "state.safetensors", doc["sha256"])
        self.model.load_state_dict({k[6:]: v for k, v in tensors.items() if k.startswith("model.")})
        _restore_optimiser(self.opt, tensors, doc["optimiser"])
        self.sched.load_state_dict(doc["scheduler"])
        self.epoch, self.best, self.bad_epochs = doc["epoch"], doc["best"], doc["bad_epochs"]
        self.history, self.seconds = doc["history"], doc["seconds"]

    def _save_state(self) -> None:
        opt_t, opt_doc = _optimiser_tensors(self.opt)
        tensors = {**{f"model.{k}": v for k, v in self.model.state_dict().items()}, **opt_t}
        sha = save_tensors(self.out / "state.safetensors", tensors)
        atomic_write_json(
            self.out / "state.json",
            {
                "net": self.net.to_dict(),
                "train": _comparable(self.cfg),
                "data_sha256": self.meta.get("dataset", {}).get("sha256"),
                "sha256": sha,
                "optimiser": opt_doc,
                "scheduler": self.sched.state_dict(),
                "epoch": self.epoch,
                "best": self.best,
                "bad_epochs": self.bad_epochs,
                "history": self.history,
                "seconds": self.seconds,
            },
        )

    # ---------------------------------------------------------------- one epoch
    def _batch_loss(self, xb, db, gb) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        dof, w = self.net.dof, self.cfg.loss
        q = xb[:, :dof].clone().requires_grad_(w.needs_gradient)
        d_hat = self.model(q, xb[:, dof:])
        g_hat = torch.autograd.grad(d_hat.sum(), q, create_graph=True)[0] if w.needs_gradient else None
        terms = loss_terms(d_hat, g_hat, db, gb)
        return total_loss(terms, w), terms

    def _train_epoch(self, bar) -> float:
        self.model.train()
        n, bs = len(self.x_tr), self.cfg.batch_size
        perm = torch.randperm(n, generator=torch.Generator().manual_seed(self.cfg.seed * 1_000_003 + self.epoch))
        total = 0.0
        with torch.random.fork_rng():
            torch.manual_seed(self.cfg.seed * 7_919 + self.epoch)  # dropout masks
            perm = perm.to(self.x_tr.device)
            for i in range(0, n - bs + 1, bs):  # full batches only (batch norm)
                idx = perm[i : i + bs]
                loss, terms = self._batch_loss(self.x_tr[idx], self.d_tr[idx], self.g_tr[idx])
                self.opt.zero_grad(set_to_none=True)
                loss.backward()
                self.opt.step()
                total += float(loss.detach()) * len(idx)
                if bar is not None:
                    bar.update(len(idx))
                    bar.set_postfix(
                        loss=f"{float(loss.detach()):.4f}",
                        dist=f"{float(terms['dist'].detach()):.4f}",
                        eik=f"{float(terms['eikonal'].detach()):.3f}",
                        dir=f"{float(terms['direction'].detach()):.3f}",
                        refresh=False,
                    )
        return total / max(1, (n // bs) * bs)

    def _val_loss(self) -> tuple[float, float]:
        self.model.eval()
        dof, w = self.net.dof, self.cfg.loss
        d_hat, g_hat = self.model.distance_and_gradient(self.x_va[:, :dof], self.x_va[:, dof:])
        terms = loss_terms(d_hat.detach(), g_hat.detach() if w.needs_gradient else None, self.d_va, self.g_va)
        return float(total_loss(terms, w)), float((d_hat.detach() - self.d_va).abs().mean())

    # --------------------------------------------------------------------- loop
    def run(self, progress: bool = True) -> TrainResult:
        from tqdm import tqdm

        t_start, stopped = time.perf_counter(), "epochs"
        seen = 0
        while self.epoch < self.cfg.epochs:
            if self.bad_epochs >= self.cfg.early_stop_patience:
                stopped = "early-stop"
                break
            if (
                self.opt.param_groups[0]["lr"] <= self.cfg.min_lr * 1.0001
                and self.bad_epochs >= self.cfg.plateau_patience
            ):
                stopped = "min-lr"
                break
            mean_epoch = self.seconds / self.epoch if self.epoch else 0.0
            if (
                self.cfg.max_minutes is not None
                and self.epoch
                and time.perf_counter() - t_start + mean_epoch > 60 * self.cfg.max_minutes
            ):
                # the next epoch would end past the budget (the mean epoch as its estimate);
                # a fresh run trains one at least
                stopped = "time"
                break
            t0 = time.perf_counter()
            with tqdm(
                total=(len(self.x_tr) // self.cfg.batch_size) * self.cfg.batch_size,
                unit="samples",
                disable=not progress,
                desc=f"epoch {self.epoch + 1}/{self.cfg.epochs}",
                leave=False,
            ) as bar:  # closed on Ctrl-C too
                train_loss = self._train_epoch(bar)
            val_loss, val_mae = self._val_loss()
            score = val_mae if self.cfg.monitor == "mae" else val_loss
            self.sched.step(score)
            dt = time.perf_counter() - t0
            self.seconds += dt
            seen += (len(self.x_tr) // self.cfg.batch_size) * self.cfg.batch_size
            self.epoch += 1
            if score < self.best:
                self.best, self.bad_epochs = score, 0
                save_checkpoint(self.out / "model.json", self.model, self._model_meta(None))
            else:
                self.bad_epochs += 1
            self.history.append(
                {
                    "epoch": self.epoch,
                    "train_loss": train_loss,
                    "val_loss": val_loss,
                    "val_mae": val_mae,
                    "lr": self.opt.param_groups[0]["lr"],
                    "seconds": dt,
                }
            )
            self._save_state()
            if progress:
                tqdm.write(
                    f"epoch {self.epoch}: train {train_loss:.5f}  val {val_loss:.5f}  val MAE {val_mae:.4f} rad  "
                    f"lr {self.opt.param_groups[0]['lr']:.2e}  {dt:.1f} s"
                )
        wall = time.perf_counter() - t_start
        best, _ = load_checkpoint(self.out / "model.json")
        val = evaluate(best.to(self.x_va.device), self.x_va, self.d_va, self.g_va)
        best = best.cpu()
        sps = seen / wall if seen else (len(self.x_tr) * self.epoch / self.seconds if self.seconds else 0.0)
        meta = self._model_meta(val)
        meta["training_run"] = {
            "epochs": self.epoch,
            "stopped": stopped,
            "train_seconds": self.seconds,
            "samples_per_s": sps,
        }
        path = save_checkpoint(self.out / "model.json", best, meta)
        return TrainResult(best, path, self.epoch, self.seconds, sps, val, stopped)

    def _model_meta(self, val: Metrics | None) -> dict:
        meta = {**self.meta, "training": self.cfg.to_dict(), "history": self.history}
        if val is not None:
            meta["metrics"] = {"validation": val.to_dict()}
        return meta


def dataset_sha256(data: str | os.PathLike | Sequence[str | os.PathLike]) -> str:
    """The manifest's sha256; for several folders, the sha256 of their manifests' (in order)."""
    shas = [hashlib.sha256((f / "manifest.json").read_bytes()).hexdigest() for f in dataset_folders(data)]
    return shas[0] if len(shas) == 1 else hashlib.sha256("".join(shas).encode()).hexdigest()


def train(
    robot,
    data: str | os.PathLike | Sequence[str | os.PathLike],
    out: str | os.PathLike,
    cfg: TrainConfig = TrainConfig(),
    net: NetConfig | None = None,
    progress: bool = True,
    command: str = "",
    val_data: str | os.PathLike | Sequence[str | os.PathLike] | None = None,
) -> TrainResult:
    """Train on generated dataset folders (``cssdf generate``; one or several, concatenated) and write
    the checkpoint to ``out``.

    ``val_data``: folder(s) validated on instead of an 8:2 split of ``data``. Needed for a warm start
    on data that includes the earlier run's training points: a split would validate on points the
    starting weights already fit (measured: results/model_panda_run_f.md, which picked its epoch 1 that way)."""
    ds = ShardDataset(data)
    check_robot(ds.manifest, robot, f"dataset {data}")
    x, d, g, dropped = learnable(ds, robot)
    net = net or NetConfig.for_robot(robot)
    folders = [str(f) for f in dataset_folders(data)]
    meta = {
        "robot": robot.name,
        "spheres_sha256": robot.description.spheres_sha256,
        "dataset": {
            "folder": folders[0] if len(folders) == 1 else folders,
            "sha256": dataset_sha256(data),
            "samples": len(ds),
            "strategy": ds.manifest["config"]["strategy"],
            "labels": ds.manifest["config"]["labels"],
            "bsr": ds.manifest.get("bsr"),
            "class_ratio": ds.manifest.get("class_ratio"),
        },
        "command": command,
    }
    meta["dataset"]["dropped_everywhere_colliding"] = dropped
    val = None
    if val_data is not None:
        vds = ShardDataset(val_data)
        check_robot(vds.manifest, robot, f"validation dataset {val_data}")
        val = learnable(vds, robot)[:3]
        meta["validation_dataset"] = {
            "folder": [str(f) for f in dataset_folders(val_data)],
            "sha256": dataset_sha256(val_data),
            "samples": len(vds),
        }
        # the resume check compares one data hash: it covers the validation folders too
        meta["dataset"]["sha256"] = hashlib.sha256(
            (meta["dataset"]["sha256"] + meta["validation_dataset"]["sha256"]).encode()
        ).hexdigest()
    return Trainer(x, d, g, net, cfg, out, meta, val).run(progress)


__all__ = ["TrainConfig", "TrainResult", "Trainer", "train", "split"]
