"""``BuildConfig``: what ``cssdf build`` is asked to do, and how its time budget is split.

The split (``DATA_SHARE``, ``SHIP_SHARE``; training gets the rest) and the training recipe
(``PHASES``) are what the Panda runs found (results/model_panda.md, docs/build.md): about a third
of the time on exact labels, training in warm-restarted phases of falling learning rate, validation
on a separate folder of new points.
"""

from __future__ import annotations

import math
import numbers
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path

from .._arrays import check_count
from .._config import check_keys
from .._io import read_yaml_mapping
from ..errors import InvalidInputError

DATA_SHARE = 0.35  # of the budget: labelling the training, validation and test folders
SHIP_SHARE = 0.10  # kept back for choosing the estimates, evaluation and the report
# training phases: (learning rate, share of the training time); each warm-starts from the best
# weights so far (the Panda runs (a)-(i) did this by hand: 2e-3 -> 5e-4 -> 1.5e-4)
PHASES = ((2e-3, 0.45), (5e-4, 0.30), (1.5e-4, 0.25))
HELD_OUT_MAX = 25_000  # samples per validation / test folder (the Panda's)
HELD_OUT_SHARE = 0.04  # of the labelled samples, per held-out folder, below that cap
LIMITS_SHARE = 0.75  # training samples inside the joint limits (the rest in the extended box)
MIN_HELD_OUT = 500
MIN_TRAIN = 4_000


@dataclass(frozen=True)
class BuildConfig:
    robot: str  # a URDF path, or a registered name (its URDF)
    out: str  # the model folder; its name is the robot's name unless ``name`` is given
    srdf: str | None = None
    spheres: str | None = None  # a sphere file; fitted (cssdf spherize) when absent
    name: str | None = None
    lock: dict[str, float] = field(default_factory=dict)  # joints frozen at a value
    budget_hours: float = 2.0  # wall time of the whole build, earlier interrupted runs included
    workers: int = 0  # CPU threads (labelling and training); 0: all
    ray: str | None = None  # "auto" or a cluster address: labelling as Ray tasks
    seed: int = 0
    device: str = "cpu"  # training device ("cuda" where a GPU is available)
    sphere_budget: int = 64
    width: int = 216  # the paper's network (docs/net.md); smaller for tests
    depth: int = 5
    batch_size: int = 1024
    estimate_samples: int = 5_000  # validation samples on which the blend / escape are chosen

    def __post_init__(self) -> None:
        for name in ("robot", "out"):
            v = getattr(self, name)
            if not isinstance(v, (str, os.PathLike)) or not str(v):
                raise InvalidInputError(f"BuildConfig.{name} must be a non-empty path or name, got {v!r}")
        for name in ("srdf", "spheres", "name", "ray"):
            v = getattr(self, name)
            if v is not None and (not isinstance(v, (str, os.PathLike)) or not str(v)):
                raise InvalidInputError(f"BuildConfig.{name} must be None or a non-empty string, got {v!r}")
        if not isinstance(self.lock, dict) or not all(
            isinstance(k, str) and isinstance(v, numbers.Real) and not isinstance(v, bool) and math.isfinite(v)
            for k, v in self.lock.items()
        ):
            raise InvalidInputError(f"BuildConfig.lock must map joint names to finite numbers, got {self.lock!r}")
        if (
            isinstance(self.budget_hours, bool)
            or not isinstance(self.budget_hours, numbers.Real)
            or not 0 < self.budget_hours < math.inf
        ):
            raise InvalidInputError(f"budget_hours must be a positive number, got {self.budget_hours!r}")
        for name in ("workers", "seed"):
            check_count(name, getattr(self, name), 0)
        if not isinstance(self.device, str) or (
            self.device not in ("cpu", "cuda") and not self.device.startswith("cuda:")
        ):
            raise InvalidInputError(f"device must be 'cpu' or 'cuda[:N]', got {self.device!r}")
        for name in ("width", "depth", "batch_size", "sphere_budget", "estimate_samples"):
            check_count(name, getattr(self, name), 1)

    @property
    def robot_name(self) -> str:
        return self.name or Path(self.out).name

    @property
    def budget_s(self) -> float:
        return 3600.0 * self.budget_hours

    @classmethod
    def from_dict(cls, doc: dict) -> "BuildConfig":
        if not isinstance(doc, dict):
            raise InvalidInputError(f"BuildConfig.from_dict takes a dict, got {type(doc).__name__}")
        check_keys(cls, doc)
        missing = [k for k in ("robot", "out") if k not in doc]
        if missing:
            raise InvalidInputError(
                f"BuildConfig needs {' and '.join(missing)} (the robot's URDF or name, the model folder)"
            )
        return cls(**doc)

    @classmethod
    def from_yaml(cls, path: str | os.PathLike) -> "BuildConfig":
        return cls.from_dict(read_yaml_mapping(path, "build config"))

    def to_dict(self) -> dict:
        return asdict(self)


__all__ = ["BuildConfig", "PHASES", "DATA_SHARE", "SHIP_SHARE"]
