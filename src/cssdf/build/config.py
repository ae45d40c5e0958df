"""``BuildConfig``: what ``cssdf build`` is asked to do, and how its time budget is split.

The split (``DATA_SHARE``, ``SHIP_SHARE``; training gets the rest) and the training recipe
(``PHASES``) are what the Panda runs found (results/model_panda.md, docs/build.md): about a third
of the time on exact labels, training in warm-restarted phases of falling learning rate, validation
on a separate folder of new points.
"""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass, field
from pathlib import Path

from .._config import check_keys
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
        if not isinstance(self.budget_hours, (int, float)) or not self.budget_hours > 0:
            raise InvalidInputError(f"budget_hours must be a positive number, got {self.budget_hours!r}")
        if self.workers < 0:
            raise InvalidInputError(f"workers must be >= 0, got {self.workers}")
        if self.device not in ("cpu", "cuda") and not self.device.startswith("cuda:"):
            raise InvalidInputError(f"device must be 'cpu' or 'cuda[:N]', got '{self.device}'")
        if min(self.width, self.depth, self.batch_size, self.sphere_budget, self.estimate_samples) < 1:
            raise InvalidInputError("width, depth, batch_size, sphere_budget and estimate_samples must be positive")

    @property
    def robot_name(self) -> str:
        return self.name or Path(self.out).name

    @property
    def budget_s(self) -> float:
        return 3600.0 * self.budget_hours

    @classmethod
    def from_dict(cls, doc: dict) -> "BuildConfig":
        check_keys(cls, doc)
        return cls(**doc)

    @classmethod
    def from_yaml(cls, path: str | os.PathLike) -> "BuildConfig":
        import yaml

        return cls.from_dict(yaml.safe_load(Path(path).read_text()) or {})

    def to_dict(self) -> dict:
        return asdict(self)


__all__ = ["BuildConfig", "PHASES", "DATA_SHARE", "SHIP_SHARE"]
