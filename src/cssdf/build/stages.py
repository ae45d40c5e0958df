"""The four stages of ``cssdf build`` (build/pipeline.py runs them): spheres, data, train, ship.

Each stage reads and writes only inside the build folder, is resumable (its tools write atomically and
skip finished work: a dataset's shards, a training run's epochs), and records its outputs and the
commands that redo it alone in ``build.json`` (build/record.py).
"""

from __future__ import annotations

import shlex
import shutil
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from .._io import read_json
from ..data.generate import GenerateConfig, generate
from ..data.relabel import relabel
from ..errors import BudgetWarning, RobotModelError, UnknownRobotError
from ..geometry.checker import ExactChecker
from ..geometry.spherize import SphereFitConfig, fit_link_spheres
from ..net.model import NetConfig
from ..net.train import TrainConfig, train
from ..robots.bundle import SPHERES, write_bundle
from ..robots.registry import REGISTRY, load_robot, registered_urdf
from ..robots.sphere_file import write_spheres
from ..robots.urdf import load_urdf_model, robot_from_urdf
from .config import (
    DATA_SHARE,
    HELD_OUT_MAX,
    HELD_OUT_SHARE,
    LIMITS_SHARE,
    MIN_HELD_OUT,
    MIN_TRAIN,
    PHASES,
    SHIP_SHARE,
    BuildConfig,
)

PILOT_SAMPLES = 1000
SPHERE_CHECK_CONFIGS = 5000


def _q(*args) -> str:
    return " ".join(shlex.quote(str(a)) for a in args)


# ------------------------------------------------------------------ robot
@dataclass(frozen=True)
class RobotSource:
    """Where the robot to build comes from (a registered name resolved to its URDF)."""

    urdf: str
    srdf: str | None
    locked: dict[str, float]


def robot_source(cfg: BuildConfig) -> RobotSource:
    """The URDF, SRDF and locked joints of the robot to build, resolved once per build."""
    urdf, locked = registered_urdf(cfg.robot)
    srdf = cfg.srdf
    if cfg.robot in REGISTRY and srdf is None:
        srdf = load_robot(cfg.robot).description.srdf
    if not urdf.endswith(".urdf"):
        raise UnknownRobotError(
            f"cannot build '{cfg.robot}': give a .urdf path or a registered name with a URDF (panda)"
        )
    return RobotSource(urdf=urdf, srdf=srdf, locked={**locked, **cfg.lock})


def check_joints(urdf: str, locked: dict[str, float]) -> list[str]:
    """Refuses prismatic joints (the field's distance is in joint units: metres and radians would mix
    in one norm); returns notes for continuous joints (modelled revolute in [-pi, pi], robots/urdf.py,
    so the field has a seam at +-pi)."""
    um = load_urdf_model(urdf, locked=locked)
    prismatic = [j.name for j in um.chain.joints if j.kind == "prismatic"]
    if prismatic:
        raise RobotModelError(
            f"joint(s) {', '.join(prismatic)} are prismatic: cssdf's field measures joint-space distance in "
            "radians, and a metre is not a radian; lock them (--lock NAME=VALUE) to build a field"
        )
    notes = []
    for jid in range(1, um.model.njoints):
        if um.model.joints[jid].nq == 2:
            notes.append(
                f"joint '{um.model.names[jid]}' is continuous: modelled as revolute in [-pi, pi] (a seam at +-pi)"
            )
    if len(um.geom.geometryObjects) == 0:
        raise RobotModelError(
            f"URDF {urdf} has no collision geometry: the sphere model and the exact checker need <collision> elements"
        )
    return notes


def spheres_stage(cfg: BuildConfig, source: RobotSource, notes: list[str], out: Path, rec: dict, progress: bool):
    """Fits (or copies) the sphere file to ``out/spheres.yaml``, writes the robot bundle, and measures
    the sphere model against the exact mesh checker; returns the robot. ``notes``: ``check_joints``'."""
    urdf, srdf, locked = source.urdf, source.srdf, source.locked
    dest = out / SPHERES
    if not dest.exists():
        if cfg.spheres:
            tmp = dest.with_name(dest.name + ".tmp")
            shutil.copyfile(cfg.spheres, tmp)
            tmp.replace(dest)
            rec["outputs"]["fit"] = {"given": str(cfg.spheres)}
            rec["commands"] = [f"cp {_q(cfg.spheres)} {_q(dest)}"]
        else:
            rec["outputs"]["fit"] = _fit(urdf, locked, cfg, dest, progress)
            rec["commands"] = [
                f"cssdf spherize {_q(urdf)} --out {_q(dest)} --budget {cfg.sphere_budget} "
                + " ".join(f"--lock {k}={v}" for k, v in locked.items())
            ]
    robot = robot_from_urdf(urdf, srdf=srdf, spheres=dest, name=cfg.robot_name, locked=locked or None)
    write_bundle(out, robot)
    if "check" not in rec["outputs"]:
        rec["outputs"]["check"] = sphere_check(robot)
    rec["outputs"]["notes"] = notes
    rec["outputs"]["summary"] = robot.summary()
    return robot


def _fit(urdf: str, locked: dict, cfg: BuildConfig, dest: Path, progress: bool) -> dict:
    t0 = time.perf_counter()
    res = fit_link_spheres(
        load_urdf_model(urdf, locked=locked),
        SphereFitConfig(budget=cfg.sphere_budget, seed=cfg.seed),
        progress=progress,
    )
    write_spheres(
        dest,
        res.spheres,
        robot=cfg.robot_name,
        comment=f"Fitted by cssdf build (budget {cfg.sphere_budget}); "
        f"max protrusion {res.max_protrusion_mm:.3f} mm of fresh surface samples (hulls of the collision geometry).",
    )
    return {
        "spheres": res.count,
        "max_protrusion_mm": res.max_protrusion_mm,
        "seconds": time.perf_counter() - t0,
        "links": [
            {
                "link": r.link,
                "spheres": r.count,
                "protrusion_mm": r.max_protrusion_mm,
                "coverage": r.coverage,
                "volume_excess": r.volume_excess,
            }
            for r in res.reports
        ],
    }


def sphere_check(robot, configs: int = SPHERE_CHECK_CONFIGS) -> dict:
    """Self-collision by the spheres vs the exact mesh checker on uniform configurations inside the
    limits: misses must be 0 (conservative spheres); false alarms are what the sphere model costs."""
    q = robot.sample_configurations(configs, torch.Generator().manual_seed(0))
    mesh = np.asarray(ExactChecker(robot).self_collision(q), bool)
    sph = np.asarray(robot.self_collision(q), bool)
    return {
        "configurations": configs,
        "mesh_colliding": int(mesh.sum()),
        "sphere_colliding": int(sph.sum()),
        "missed": int((mesh & ~sph).sum()),
        "false_alarm_rate": float((sph & ~mesh).sum() / max(1, (~mesh).sum())),
    }


# ------------------------------------------------------------------ data
def _boxes_differ(robot) -> bool:
    c = robot.cspace
    return not (np.allclose(c.lower, c.extended_lower) and np.allclose(c.upper, c.extended_upper))


def plan_held_out(cfg: BuildConfig, robot, rate: float) -> dict:
    """Held-out folders sized from the pilot's rate (samples/s); the training folders are sized later
    (``size_training``) from the rate measured on the validation folder, which is long enough to be
    right (a 1 000-sample pilot is dominated by fixed costs: it read half the real rate on the UR5)."""
    n = rate * DATA_SHARE * cfg.budget_s
    held = int(min(HELD_OUT_MAX, max(MIN_HELD_OUT, HELD_OUT_SHARE * n)))
    extended = _boxes_differ(robot)
    seed = 1000 * cfg.seed
    folders = {
        "val": dict(samples=held, box="limits", strategy="complete", seed=seed + 3),
        "test_limits": dict(samples=held, box="limits", strategy="complete", seed=seed + 4),
        "test_limits_balanced": dict(samples=held, box="limits", strategy="balanced", seed=seed + 5),
    }
    if extended:
        folders["test_extended_balanced"] = dict(samples=held, box="extended", strategy="balanced", seed=seed + 6)
    for doc in folders.values():
        doc.update(group_size=1, shard_size=min(25_000, held))  # one configuration per point (docs/build.md)
    return {
        "pilot_rate_samples_per_s": rate,
        "held_out_samples": held,
        "minimal": held == MIN_HELD_OUT,
        "folders": folders,
    }


def size_training(cfg: BuildConfig, robot, plan: dict, rate: float, data_left_s: float) -> None:
    """Adds the training folders to ``plan``: what the data time left buys at ``rate``, less the
    held-out folders still to make (each labelled twice: generated, then relabelled)."""
    todo = sum(2 * v["samples"] for k, v in plan["folders"].items() if k != "val")
    train = int(rate * data_left_s * 0.95) - todo  # 5 %: Python and file overhead beyond the labelling
    plan["minimal"] = plan["minimal"] or train < MIN_TRAIN
    train = max(MIN_TRAIN, train)
    extended = _boxes_differ(robot)
    shard = int(min(25_000, max(500, train // 8)))
    limits = int(train * (LIMITS_SHARE if extended else 1.0))
    seed = 1000 * cfg.seed
    folders = {
        "train_limits": dict(
            samples=limits,
            box="limits",
            strategy="complete",
            seed=seed + 1,
            group_size=1,
            shard_size=min(shard, limits),
        )
    }
    if extended:
        folders["train_extended"] = dict(
            samples=train - limits,
            box="extended",
            strategy="complete",
            seed=seed + 2,
            group_size=1,
            shard_size=min(shard, train - limits),
        )
    plan.update(rate_samples_per_s=rate, train_samples=train, folders={**plan["folders"], **folders})


def _make_folder(cfg: BuildConfig, robot, out: Path, name: str, spec: dict, rec: dict, progress: bool) -> dict:
    path = out / "data" / name
    t0 = time.perf_counter()
    gcfg = GenerateConfig(**spec)
    doc = generate(robot, path, gcfg, progress=progress, ray=cfg.ray, workers=cfg.workers)
    rate = doc.get("last_run", {}).get("samples_per_s")
    rec["commands"].append(
        f"cssdf generate --robot {_q(out)} --samples {gcfg.samples} --out {_q(path)} --box {gcfg.box} "
        f"--strategy {gcfg.strategy} "
        f"--group-size 1 --seed {gcfg.seed} --shard-size {gcfg.shard_size}" + (f" --ray {cfg.ray}" if cfg.ray else "")
    )
    if not name.startswith("train"):  # held-out labels at the stored float32 inputs (docs/data.md)
        doc = relabel(path, progress=progress, robot=robot)
        rec["commands"].append(f"python -m cssdf.data.relabel {_q(path)}")
    return {
        "samples": doc["counts"]["samples"] if "counts" in doc else sum(r["count"] for r in doc["shards"].values()),
        "bsr": doc["bsr"],
        "class_ratio": doc["class_ratio"],
        "seconds": time.perf_counter() - t0,
        "samples_per_s": rate,
        **spec,
    }


def data_stage(cfg: BuildConfig, robot, out: Path, rec: dict, progress: bool, save=lambda: None) -> dict[str, Path]:
    """Pilot -> held-out sizes -> validation folder (its rate sizes the training folders) -> the rest.
    ``save`` writes the record: after the plan and after each folder (a killed run must find the same
    sizes, or the generator would refuse its own folders)."""
    outputs, t_run = rec["outputs"], time.perf_counter()
    if "plan" not in outputs:
        t0 = time.perf_counter()
        doc = generate(
            robot,
            out / "data" / "pilot",
            GenerateConfig(
                samples=PILOT_SAMPLES, box="limits", group_size=1, shard_size=PILOT_SAMPLES, seed=1000 * cfg.seed
            ),
            progress=False,
        )
        rate = doc.get("last_run", {}).get("samples_per_s") or PILOT_SAMPLES / (time.perf_counter() - t0)
        outputs["plan"] = plan_held_out(cfg, robot, rate)
        save()
        if outputs["plan"]["minimal"]:  # said now, not after the build has run over its budget
            need = 2 * MIN_HELD_OUT * len(outputs["plan"]["folders"]) + MIN_TRAIN
            warnings.warn(
                f"the budget ({cfg.budget_hours:g} h) is too small for the data this robot needs at the measured "
                f"{rate:.0f} samples/s: the folders are raised to their minimum sizes, "
                f"about {need / rate / 60:.1f} min of "
                "labelling, and the build will run over its budget",
                BudgetWarning,
                stacklevel=2,
            )
    plan, done = outputs["plan"], outputs.setdefault("folders", {})
    if "val" not in done:
        done["val"] = _make_folder(cfg, robot, out, "val", plan["folders"]["val"], rec, progress)
        save()
    if "train_samples" not in plan:
        rate = done["val"]["samples_per_s"] or plan["pilot_rate_samples_per_s"]
        spent = rec["seconds"] + time.perf_counter() - t_run  # earlier runs of this stage, and this one so far
        size_training(cfg, robot, plan, rate, DATA_SHARE * cfg.budget_s - spent)
        save()
    for name, spec in plan["folders"].items():
        if name not in done:
            done[name] = _make_folder(cfg, robot, out, name, spec, rec, progress)
            save()
    return {name: out / "data" / name for name in plan["folders"]}


# ------------------------------------------------------------------ train
def train_stage(
    cfg: BuildConfig,
    robot,
    out: Path,
    folders: dict[str, Path],
    rec: dict,
    budget_left_s: float,
    progress: bool,
    save=lambda: None,
) -> Path:
    """Warm-restarted phases (``PHASES``) inside the training time left; returns the folder of the
    phase whose best validation MAE is lowest."""
    plan = rec["outputs"].setdefault("phases", {})
    if "budget_s" not in rec["outputs"]:
        rec["outputs"]["budget_s"] = max(0.0, budget_left_s - SHIP_SHARE * cfg.budget_s)
        save()
    total = rec["outputs"]["budget_s"]
    net = NetConfig.for_robot(robot, width=cfg.width, depth=cfg.depth, batch_norm=False, dropout=0.0, activation="silu")
    data = [str(folders[k]) for k in folders if k.startswith("train")]
    prev, carried = None, 0.0  # time a phase left unused (it stopped early) goes to the next
    for k, (lr, share) in enumerate(PHASES):
        path = out / "train" / f"phase_{k + 1}"
        state = path / "state.json"
        used = _seconds(state)
        budget = share * total + carried
        info = plan.setdefault(str(k + 1), {"lr": lr, "budget_s": budget})
        if info.get("status") != "done":
            tcfg = TrainConfig(
                epochs=100_000,
                batch_size=cfg.batch_size,
                lr=lr,
                seed=cfg.seed,
                init_from=None if prev is None else str(prev / "model.json"),
                max_minutes=max(0.0, budget - used) / 60,
                device=cfg.device,
            )
            if progress:  # the phase is time-bound: its end is the stage's ETA
                end = time.strftime("%H:%M", time.localtime(time.time() + max(0.0, budget - used)))
                print(
                    f"train phase {k + 1}/{len(PHASES)}: lr {lr:g}, {max(0.0, budget - used) / 60:.1f} min, "
                    f"ends by {end}",
                    flush=True,
                )
            res = train(
                robot,
                data,
                path,
                tcfg,
                net,
                progress=progress,
                val_data=str(folders["val"]),
                command=f"cssdf build phase {k + 1}",
            )
            info.update(
                status="done",
                stopped=res.stopped,
                epochs=res.epochs,
                val_mae=res.val.mae,
                seconds=res.wall_s,
                samples_per_s=res.samples_per_s,
            )
            rec["commands"].append(
                f"cssdf train --robot {_q(out)} --data {' '.join(map(_q, data))} --val-data {_q(folders['val'])} "
                f"--out {_q(path)} "
                f"--epochs 100000 --batch-size {cfg.batch_size} --lr {lr} --width {cfg.width} --depth {cfg.depth} "
                "--dropout 0 "
                f"--no-batch-norm --activation silu --seed {cfg.seed} --max-minutes {max(0.0, budget - used) / 60:.2f}"
                + ("" if prev is None else f" --init-from {_q(prev / 'model.json')}")
            )
            save()
        carried = max(0.0, budget - info.get("seconds", budget))
        prev = path
    best = min(plan, key=lambda i: plan[i].get("val_mae", np.inf))
    rec["outputs"]["best_phase"] = int(best)
    return out / "train" / f"phase_{best}"


def _seconds(state: Path) -> float:
    if not state.exists():
        return 0.0
    return float(read_json(state).get("seconds", 0.0))


def curve(out: Path) -> list[dict]:
    """Every phase's epochs in one history (epochs numbered across phases)."""
    history, offset = [], 0
    for path in sorted((out / "train").glob("phase_*/state.json")):
        h = read_json(path).get("history", [])
        history += [{**e, "epoch": e["epoch"] + offset} for e in h]
        offset += len(h)
    return history


__all__ = [
    "spheres_stage",
    "data_stage",
    "train_stage",
    "plan_held_out",
    "size_training",
    "check_joints",
    "robot_source",
    "RobotSource",
    "sphere_check",
    "curve",
]
