"""The build's last stage: choose the field's estimates on validation, measure network and field on
the held-out folders, run the certified-sign and latency checks, and write the loadable field
(``model.json`` + ``model.safetensors`` + the robot bundle) at the top of the build folder."""

from __future__ import annotations

from pathlib import Path

import torch

from ..field.distance_field import DistanceField
from ..net.checkpoint import load_checkpoint, save_checkpoint
from ..net.metrics import evaluate, metrics_from_predictions
from .checks import latency, sign_check
from .config import BuildConfig
from .evaluate import choose_estimates, field_predictions, held_out_samples, plot_curve
from .stages import curve

SIGN_SAMPLES = 20_000


def ship_stage(
    cfg: BuildConfig, robot, out: Path, folders: dict[str, Path], best: Path, rec: dict, progress: bool
) -> Path:
    from tqdm import tqdm

    model, meta = load_checkpoint(best / "model.json", robot=robot)
    field = DistanceField(model, robot, meta)
    tests = [k for k in folders if k.startswith("test")]
    outputs = rec["outputs"]
    with tqdm(total=3 + len(tests), desc="ship", disable=not progress) as bar:
        _, lines = choose_estimates(field, str(folders["val"]), limit=cfg.estimate_samples)
        outputs["estimates"] = {"blend": field.blend.to_dict(), "escape": field.escape.to_dict(), "table": lines}
        bar.update()
        metrics = {}
        for name in tests:
            x, d, g = held_out_samples(robot, str(folders[name]))
            inside = torch.as_tensor(robot.within_limits(x[:, : robot.dof]))
            d_hat, g_hat = field_predictions(field, x)  # once: the within-limits row is a subset of it
            metrics[name] = {
                "network": evaluate(model, x, d, g).to_dict(),
                "field": metrics_from_predictions(d_hat, g_hat, d, g).to_dict(),
                "field_within_limits": metrics_from_predictions(
                    d_hat[inside], g_hat[inside], d[inside], g[inside]
                ).to_dict(),
            }
            bar.update()
        outputs["metrics"] = metrics
        outputs["signs"] = sign_check(field, SIGN_SAMPLES, seed=cfg.seed).to_dict()
        bar.update()
        lat = latency(field)
        outputs["latency"] = None if lat is None else lat.to_dict()
        bar.update()
    history = curve(out)
    if history:
        plot_curve(history, out / "curve.png", f"{robot.name}: learning curve (all phases)")
    keep = {k: v for k, v in meta.items() if k not in ("format", "net", "weights", "weights_sha256", "metrics")}
    keep.update(
        metrics={"test": metrics},
        first_order=field.blend.to_dict(),
        escape=field.escape.to_dict(),
        built={"record": "build.json", "phase": best.name},
        history=history,
    )
    save_checkpoint(out / "model.json", model, keep)
    rec["commands"].append("the build command with --redo ship")
    return out / "model.json"


__all__ = ["ship_stage"]
