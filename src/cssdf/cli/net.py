"""``cssdf train``, ``cssdf eval``, ``cssdf export``: the network's commands."""

from __future__ import annotations

import argparse
import json
import shlex
import sys


def _robot_of(data: str, name: str | None):
    from ..robots.registry import load_robot  # lazy: import time of the CLI

    if name:
        return load_robot(name)
    from ..data.dataset import read_manifest  # lazy: import time of the CLI

    return load_robot(read_manifest(data)["robot"])


def _train(args: argparse.Namespace) -> int:
    import torch

    from ..net.model import NetConfig  # lazy: import time of the CLI
    from ..net.train import TrainConfig, train  # lazy: import time of the CLI

    if args.threads:
        torch.set_num_threads(args.threads)
    robot = _robot_of(args.data[0], args.robot)
    cfg = TrainConfig.from_yaml(args.config) if args.config else TrainConfig()
    over = {
        k: v
        for k, v in (
            ("epochs", args.epochs),
            ("batch_size", args.batch_size),
            ("lr", args.lr),
            ("max_minutes", args.max_minutes),
            ("seed", args.seed),
            ("monitor", args.monitor),
            ("init_from", args.init_from),
            ("split", args.split),
        )
        if v is not None
    }
    cfg = TrainConfig.from_dict({**cfg.to_dict(), **over})
    net_over = {
        k: v
        for k, v in (
            ("width", args.width),
            ("depth", args.depth),
            ("dropout", args.dropout),
            ("frequencies", args.frequencies),
            ("activation", args.activation),
        )
        if v is not None
    }
    if args.no_batch_norm:
        net_over["batch_norm"] = False
    net = NetConfig.for_robot(robot, **net_over)
    command = "cssdf " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    val = None if not args.val_data else (args.val_data if len(args.val_data) > 1 else args.val_data[0])
    res = train(
        robot, args.data if len(args.data) > 1 else args.data[0], args.out, cfg, net, command=command, val_data=val
    )
    print(
        f"trained {res.epochs} epochs ({res.stopped}) in {res.wall_s:.0f} s, {res.samples_per_s:.0f} samples/s "
        f"-> {res.checkpoint}"
    )
    print("validation split:")
    print(res.val.table())
    if args.test:
        from ..net.metrics import evaluate_folder  # lazy: import time of the CLI
        from ..net.checkpoint import read_meta, save_checkpoint  # lazy: import time of the CLI

        m = evaluate_folder(res.model, args.test, robot)
        meta = read_meta(res.checkpoint)
        meta["metrics"]["test"] = {"folder": args.test, **m.to_dict()}
        save_checkpoint(
            res.checkpoint,
            res.model,
            {k: v for k, v in meta.items() if k not in ("format", "net", "weights", "weights_sha256")},
        )
        print(f"held-out test set {args.test}:")
        print(m.table())
    return 0


def _eval(args: argparse.Namespace) -> int:
    from ..field.pretrained import load_field  # lazy: import time of the CLI
    from ..net.metrics import evaluate_folder  # lazy: import time of the CLI

    field = load_field(args.model)
    if args.field:  # what the DistanceField answers: the network inside its certified bounds
        from ..build.evaluate import field_metrics, held_out_samples  # lazy: import time of the CLI

        m = field_metrics(field, *held_out_samples(field.robot, args.data))
    else:
        m = evaluate_folder(field.model, args.data, field.robot)
    print(f"{'field' if args.field else 'model'} {args.model} on {args.data}:")
    print(m.table())
    if args.json:
        print(json.dumps(m.to_dict(), indent=2))
    return 0


def _export(args: argparse.Namespace) -> int:
    import contextlib
    import io

    from ..field.export import export  # lazy: import time of the CLI
    from ..field.pretrained import load_field  # lazy: import time of the CLI

    field = load_field(args.model)
    out = args.out or f"{field.robot.name}.{'pt' if args.format == 'torchscript' else 'onnx'}"
    with contextlib.redirect_stdout(io.StringIO()):  # the ONNX exporter narrates its passes
        path = export(field.model, out, args.format)
    print(
        f"wrote {path} ({args.format}): inputs q (M, {field.robot.dof}), p (M, {field.robot.workspace_dim}) "
        "float32 -> d (M,) rad"
    )
    return 0


def add_net_commands(sub) -> None:
    tr = sub.add_parser("train", help="train a CSSDF-Net on a generated dataset (resumes after a kill)")
    tr.add_argument("--data", required=True, nargs="+", help="dataset folder(s); several are concatenated")
    tr.add_argument("--out", required=True)
    tr.add_argument("--robot", help="default: the dataset's robot")
    tr.add_argument("--config", help="YAML file of TrainConfig fields")
    tr.add_argument("--epochs", type=int)
    tr.add_argument("--batch-size", type=int)
    tr.add_argument("--lr", type=float)
    tr.add_argument("--seed", type=int)
    tr.add_argument("--max-minutes", type=float, help="wall-time budget of this run (rerun to continue)")
    tr.add_argument("--monitor", help="validation metric for best model / scheduler / early stop: mae (default) | loss")
    tr.add_argument("--split", help="validation split: point (default; held-out points) | sample (the paper's)")
    tr.add_argument("--init-from", help="start from these weights (checkpoint folder/JSON or a run's state.json)")
    tr.add_argument("--width", type=int)
    tr.add_argument("--depth", type=int)
    tr.add_argument("--dropout", type=float)
    tr.add_argument("--frequencies", type=int)
    tr.add_argument("--activation", help="relu (paper) | silu | softplus")
    tr.add_argument("--no-batch-norm", action="store_true", help="leave out the paper's batch normalisation")
    tr.add_argument("--threads", type=int, default=0)
    tr.add_argument(
        "--val-data",
        nargs="+",
        help="validate on these folder(s) instead of an 8:2 split of --data (all of --data trains)",
    )
    tr.add_argument("--test", help="held-out dataset folder: its metrics are stored in the model JSON")
    tr.set_defaults(func=_train)

    ev = sub.add_parser("eval", help="metrics of a model on a labelled dataset")
    ev.add_argument("--model", required=True, help="a shipped name (planar2, panda) or a checkpoint path")
    ev.add_argument("--data", required=True)
    ev.add_argument("--json", action="store_true")
    ev.add_argument(
        "--field",
        action="store_true",
        help="score the query engine's answers (certified bounds applied), not the raw network",
    )
    ev.set_defaults(func=_eval)

    xp = sub.add_parser("export", help="export a model's network (torchscript | onnx)")
    xp.add_argument("--model", required=True, help="a shipped name or a checkpoint path")
    xp.add_argument("--format", required=True, choices=["torchscript", "onnx"])
    xp.add_argument("--out")
    xp.set_defaults(func=_export)
