"""A trained model measured on held-out sets, and the query estimates chosen on validation: what the
build's ship stage (``ship.py``) uses, and ``cssdf package`` (``main``), which puts a trained model into
the package as a pretrained field (held-out metrics into its JSON, copied to ``cssdf/field/pretrained/<name>/``):

    cssdf package --model models/panda --name panda --test data/panda_test data/panda_test_balanced

Two kinds of metrics per test set: ``network`` (the raw CSSDF-Net, as `cssdf eval` prints) and
``field`` (what `DistanceField.query` answers: the network closed with its own self term and corrected
by the certified lower bound, docs/query.md).
"""

from __future__ import annotations

import argparse
import shlex
import shutil
import sys
from pathlib import Path

import torch

from ..data.dataset import ShardDataset
from ..field.distance_field import DistanceField
from ..field.rules.escape import Escape
from ..field.rules.first_order import Blend
from ..field.pretrained import PRETRAINED_DIR
from ..net.checkpoint import load_checkpoint, read_meta, save_checkpoint
from ..net.metrics import evaluate, metrics_from_predictions
from ..data.dataset import learnable
from ..geometry.checker import ExactChecker
from ..robots.registry import load_robot
from ..robots.robot import check_robot
from ..scenes.benchmarks import scene_names
from ..scenes.scene import Scene


def held_out_samples(robot, folder: str) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """A held-out folder's learnable samples, read once (checked to be this robot's)."""
    ds = ShardDataset(folder)
    check_robot(ds.manifest, robot, f"dataset {folder}")
    x, d, g, _ = learnable(ds, robot)
    return x, d, g


def field_predictions(field: DistanceField, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """What ``DistanceField.query`` answers for each sample's (q, p): ``d (n,)``, ``grad (n, dof)``."""
    dof = field.robot.dof
    ds, gs = [], []
    for i in range(0, len(x), 4096):
        res = field.query(x[i : i + 4096, :dof], x[i : i + 4096, None, dof:])
        ds.append(res.distance)
        gs.append(res.gradient)
    return torch.cat(ds), torch.cat(gs)


def field_metrics(field: DistanceField, x: torch.Tensor, d: torch.Tensor, g: torch.Tensor):
    """Metrics of what ``DistanceField.query`` answers for each sample's (q, p)."""
    return metrics_from_predictions(*field_predictions(field, x), d, g)


# candidate first-order blends (full, none, inside_full, inside_none), rad; the first is "off"
BLENDS = (
    (0, 0, 0, 0),
    (0.1, 0.2, 0.05, 0.1),
    (0.2, 0.4, 0.1, 0.2),
    (0.4, 0.8, 0.1, 0.2),
    (0.4, 0.8, 0.2, 0.4),
    (0.4, 0.8, 0.0, 0.4),
    (0.1, 0.2, 0.1, 0.2),
)
EIKONAL_SLACK = 1.1  # a blend may raise the mean | |grad| - 1 | by at most 10 % over the network's


ESCAPES = (0, 12, 24)  # candidate SQP iterations of the escape estimate (0: off; escape.py)


def choose_estimates(field: DistanceField, folder: str, limit: int | None = None) -> tuple[Blend, list[str]]:
    """The first-order blend and the escape estimate for this model, chosen together on a validation
    folder (never the test sets): the highest gradient similarity among the candidates whose gradient
    norm error stays within ``EIKONAL_SLACK`` of the field's with both off (a blend can buy direction
    with steep gradients, first_order.py). Sets both on ``field``; returns the blend and the table.
    ``limit``: the folder's first ``limit`` samples only (shards are shuffled; cssdf build uses 5 000)."""
    x, d, g = (t[:limit] for t in held_out_samples(field.robot, folder))
    rows, best, base = [], None, None
    for iterations in ESCAPES:
        for spec in BLENDS:
            field.blend, field.escape = Blend(*spec), Escape(iterations)
            d_hat, g_hat = field_predictions(field, x)
            m = metrics_from_predictions(d_hat, g_hat, d, g)
            steep = float(
                (g_hat.norm(dim=-1) > 3).double().mean()
            )  # the tail the mean hides (reported, not a criterion)
            base = base if base is not None else m.grad_norm_error
            ok = m.grad_norm_error <= EIKONAL_SLACK * base
            if ok and (best is None or m.grad_similarity > best[2].grad_similarity):
                best = (field.blend, field.escape, m)
            rows.append(
                f"| {iterations} | {spec} | {m.mae:.4f} | {m.grad_similarity:.4f} | {m.grad_norm_error:.4f} "
                f"| {100 * steep:.2f} % | {'yes' if ok else 'no'} |"
            )
    field.blend, field.escape = best[0], best[1]
    lines = [
        f"## First-order blend and escape estimate, chosen on `{folder}` ({len(x)} samples)",
        "",
        f"Highest gradient similarity whose gradient norm error is within {EIKONAL_SLACK}x the field's with both off "
        "(docs/query.md, 'First-order blend', 'Escape estimate'). "
        f"Chosen: blend {best[0].to_dict()}, escape {best[1].to_dict()}.",
        "",
        "| escape iterations | blend (full, none, inside_full, inside_none) rad | MAE | similarity "
        "| gradient norm error "
        "| share with gradient norm > 3 | admissible |",
        "|---|---|---|---|---|---|---|",
    ]
    return best[0], lines + rows + [""]


def plot_curve(history: list[dict], path: Path, title: str) -> None:
    """Validation MAE and training loss per epoch (the measured learning curve)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ep = [h["epoch"] for h in history]
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.semilogy(ep, [h["val_mae"] for h in history], label="validation MAE (rad)")
    ax.semilogy(ep, [h["train_loss"] for h in history], label="training loss")
    ax.set_xlabel("epoch")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    ax.set_title(title)
    fig.savefig(path, dpi=100, bbox_inches="tight")
    plt.close(fig)


def _spheres_hit(robot, q: torch.Tensor, cloud: torch.Tensor) -> torch.Tensor:
    """``(B,)``: some cloud point lies inside some sphere of the robot at ``q (B, dof)``."""
    s = robot.spheres(q.double())
    return torch.stack([(torch.cdist(cloud.double(), sb[:, :-1]) < sb[:, -1]).any() for sb in s])


def scene_safety(field: DistanceField, configs: int = 400, spacing: float = 0.02) -> list[str]:
    """Field vs the exact mesh checker on every shipped MotionBenchMaker scene: the rate of
    missed collisions (field says free, convex-hull meshes collide) is the error that hurts people."""
    if field.robot.workspace_dim != 3:
        return []
    checker = ExactChecker(field.robot)
    lines = [
        "## Against the exact mesh checker on the shared scenes",
        "",
        f"{configs} random configurations inside the joint limits per scene, cloud spacing {spacing} m; "
        "'colliding' = the "
        "convex-hull meshes touch the scene (self-collision excluded on both sides: the field's answer for the scene "
        "points alone is compared, configurations the field calls self-colliding are left out). 'spheres' = the sphere "
        "model the field is trained on (a cloud point inside a sphere); the field's own misses beyond the spheres' are "
        "its network's (docs/query.md, 'Certified signs').",
        "",
        "| scene | points | mesh colliding | spheres colliding | field colliding "
        "| missed by the field (free, mesh colliding) "
        "| missed by the spheres | false alarms (field) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for k, name in enumerate(scene_names()):
        scene = Scene.benchmark(name)
        cloud = torch.as_tensor(scene.point_cloud(spacing))
        q = field.robot.sample_configurations(configs, generator=torch.Generator().manual_seed(k))
        self_ok = field.query(q, grad=False).distance >= 0
        q = q[self_ok]
        pred = field.query(q, cloud, grad=False).distance < 0
        mesh = torch.as_tensor(checker.scene_collision(q, scene))
        sph = _spheres_hit(field.robot, q, cloud)
        lines.append(
            f"| {scene.name} | {len(cloud)} | {int(mesh.sum())} | {int(sph.sum())} | {int(pred.sum())} "
            f"| {int((~pred & mesh).sum())} "
            f"| {int((~sph & mesh).sum())} | {int((pred & ~mesh).sum())} |"
        )
    return lines + [""]


def ship(model_dir: str, name: str, tests: list[str], reason: str, command: str, val: str | None = None) -> Path:
    meta = read_meta(model_dir)
    robot = load_robot(meta["robot"])
    model, meta = load_checkpoint(model_dir, robot=robot)
    field = DistanceField(model, robot, meta)
    blend_lines = []
    if val:
        blend, blend_lines = choose_estimates(field, val)
        print("\n".join(blend_lines))
    metrics = dict(meta.get("metrics", {}))
    metrics["test"] = {}
    report = [
        f"# Shipped field `{name}`",
        "",
        f"Command: `{command}`",
        "",
        f"Training: `{meta.get('command', '')}`",
        "",
        "Architecture: "
        f"{model.cfg.to_dict() | {'q_lower': '...', 'q_upper': '...', 'p_lower': '...', 'p_upper': '...'}}",
        "",
        f"Why this configuration: {reason}",
        "",
        f"Training run: {meta.get('training_run')}",
        "",
    ] + blend_lines
    for folder in tests:
        x, d, g = held_out_samples(robot, folder)
        net_m = evaluate(model, x, d, g)
        fld_m = field_metrics(field, x, d, g)
        inside = torch.as_tensor(robot.within_limits(x[:, : robot.dof]))  # where a robot operates (docs/net.md)
        lim_m = evaluate(model, x[inside], d[inside], g[inside])
        metrics["test"][Path(folder).name] = {
            "network": net_m.to_dict(),
            "field": fld_m.to_dict(),
            "network_within_limits": lim_m.to_dict(),
        }
        lines = [
            f"## held-out set `{folder}`",
            "",
            "| metric | network | field (query engine) | network, q within the joint limits |",
            "|---|---|---|---|",
        ]
        for a, b, c in zip(net_m.table().splitlines(), fld_m.table().splitlines(), lim_m.table().splitlines()):
            lines.append(f"| {a[:29].strip()} | {a[29:].strip()} | {b[29:].strip()} | {c[29:].strip()} |")
        print("\n".join(lines))
        report += lines + [""]
    safety = scene_safety(field)
    print("\n".join(safety))
    report += safety
    keep = {
        k: v for k, v in meta.items() if k not in ("format", "net", "weights", "weights_sha256", "metrics", "shipped")
    }
    keep["metrics"] = metrics
    keep["first_order"] = field.blend.to_dict()
    keep["escape"] = field.escape.to_dict()
    keep["shipped"] = {"command": command, "reason": reason}
    dest = PRETRAINED_DIR / name
    dest.mkdir(parents=True, exist_ok=True)
    path = save_checkpoint(Path(model_dir) / "model.json", model, keep)
    for suffix in (".json", ".safetensors"):
        shutil.copyfile(path.with_suffix(suffix), dest / f"model{suffix}")
    Path("results").mkdir(exist_ok=True)
    if meta.get("history"):
        plot_curve(meta["history"], Path(f"results/model_{name}_curve.png"), f"{name}: learning curve")
        report += [f"Learning curve: `results/model_{name}_curve.png`", ""]
    Path(f"results/model_{name}.md").write_text("\n".join(report) + "\n")
    return dest


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="cssdf package")
    p.add_argument("--model", required=True)
    p.add_argument("--name", required=True)
    p.add_argument("--test", nargs="+", default=[])
    p.add_argument("--reason", default="")
    p.add_argument(
        "--val",
        help=(
            "validation folder on which the first-order blend and the escape estimate are chosen "
            "(else the model's own, or off)"
        ),
    )
    args = p.parse_args(argv)
    command = "cssdf package " + " ".join(shlex.quote(a) for a in (argv if argv is not None else sys.argv[1:]))
    print(f"shipped to {ship(args.model, args.name, args.test, args.reason, command, args.val)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
