"""``cssdf build``: from a URDF to a loadable, evaluated field in one command (docs/build.md).

``build(cfg)`` runs the stages spheres -> data -> train -> ship, each resumable, inside one wall-time
budget that counts every run of the folder, and writes ``report.md`` / ``report.json`` after each stage,
so a killed build shows how far it got.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from .._io import file_sha256, writable_path
from ..errors import InvalidInputError, MissingFileError
from .config import BuildConfig
from .ship import ship_stage
from .record import STAGES, BuildRecord
from .report import write_report, verdict
from .stages import check_joints, data_stage, robot_source, spheres_stage, train_stage


@dataclass(frozen=True)
class BuildResult:
    field_path: Path  # what cssdf.load_field loads
    report: Path
    seconds: float  # over every run of this folder
    warnings: list[str]


def identity(cfg: BuildConfig, source) -> dict:
    """What makes two builds the same robot (``source``: stages.RobotSource): a folder holding another is refused."""
    urdf, srdf, locked = source.urdf, source.srdf, source.locked
    return {
        "robot": cfg.robot_name,
        "urdf_sha256": file_sha256(urdf) if Path(urdf).is_file() else None,
        "srdf_sha256": None if srdf is None else file_sha256(srdf),
        "locked": {k: float(v) for k, v in sorted(locked.items())},
        "spheres": file_sha256(cfg.spheres) if cfg.spheres else f"fit:{cfg.sphere_budget}:{cfg.seed}",
    }


def build(cfg: BuildConfig, progress: bool = True, command: str = "", redo: str | None = None) -> BuildResult:
    """Runs (or resumes) the build into ``cfg.out``. ``redo``: a stage name; it and every later stage
    run again (their outputs are overwritten; data folders are resumed, not regenerated)."""
    import numba
    import torch

    if not isinstance(cfg, BuildConfig):
        raise InvalidInputError(
            "build takes a BuildConfig (BuildConfig(robot=..., out=...) or BuildConfig.from_yaml), "
            f"got {type(cfg).__name__}"
        )
    if cfg.device.startswith("cuda") and not torch.cuda.is_available():  # said before any stage spends time
        raise InvalidInputError(
            f"device '{cfg.device}': torch sees no CUDA device on this machine (torch.cuda.is_available() is False); "
            "use device 'cpu'"
        )
    writable_path(cfg.out, "build folder")
    import torch

    if redo is not None and redo not in STAGES:
        raise InvalidInputError(f"unknown stage '{redo}': valid are {', '.join(STAGES)}")
    if cfg.spheres and not Path(cfg.spheres).is_file():
        raise MissingFileError(f"sphere file {cfg.spheres} not found")
    source = robot_source(cfg)
    notes = check_joints(source.urdf, source.locked)  # a robot cssdf cannot build is refused before anything is written
    out = Path(cfg.out)
    rec = BuildRecord(out, identity(cfg, source), cfg.to_dict())
    out.mkdir(parents=True, exist_ok=True)
    if redo is not None:
        for name in STAGES[STAGES.index(redo) :]:
            if name != "spheres":  # the sphere file is the robot's identity: never refitted under data made with it
                rec.doc["stages"].pop(name, None)
    rec.save()
    if cfg.workers:
        numba.set_num_threads(cfg.workers)
        torch.set_num_threads(cfg.workers)
    command = command or f"cssdf build {cfg.robot} --out {cfg.out} --budget-hours {cfg.budget_hours}"

    with rec.timed("spheres") as st:
        robot = spheres_stage(cfg, source, notes, out, st, progress)
    rec.finish("spheres")
    write_report(out, cfg, rec.doc, command)
    with rec.timed("data") as st:
        folders = data_stage(cfg, robot, out, st, progress, save=rec.save)
    rec.finish("data")
    write_report(out, cfg, rec.doc, command)
    if not rec.done("train"):
        with rec.timed("train") as st:
            best = train_stage(cfg, robot, out, folders, st, cfg.budget_s - rec.spent_s, progress, save=rec.save)
        rec.finish("train")
        write_report(out, cfg, rec.doc, command)
    best = out / "train" / f"phase_{rec.stage('train')['outputs']['best_phase']}"
    if not rec.done("ship"):
        with rec.timed("ship") as st:
            ship_stage(cfg, robot, out, folders, best, st, progress)
        rec.finish("ship")
    report = write_report(out, cfg, rec.doc, command)
    return BuildResult(field_path=out / "model.json", report=report, seconds=rec.spent_s, warnings=verdict(rec.doc))


__all__ = ["BuildConfig", "BuildResult", "build"]
