"""``MPCConfig``: every setting of ``cssdf.SafeMPC`` in one frozen, validated value (docs/control.md).

``SafeMPC(field, config=MPCConfig(horizon=10))``; ``MPCConfig.from_yaml(path)`` reads the same keys from a
YAML mapping (unknown keys are an error). Values that need the robot (the weight matrices' size, the
default speed limits) are checked by ``SafeMPC`` against the field's robot.
"""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass, fields, replace

import numpy as np

from .._arrays import check_count, check_number
from .._config import check_keys
from .._io import read_yaml_mapping
from ..errors import InvalidInputError, NonFiniteInputError
from .qp import MAX_ITER, STALL_SOLVERS

GAMMA = 0.05  # rad: the barrier's margin
ANTICIPATION = 0.1  # s: the margin grows by rho * anticipation while a term closes in
TRUNCATION_MARGIN = 0.1  # rad: a term is asked this far beyond where its k = 0 row could first bind
# a moving cloud asked from need with its closing speed also measured on a coarse copy out to max_distance
# ("coarse"), asked out to max_distance itself ("cap"), or from need as the others ("need")
MOVING_TRUNCATIONS = ("coarse", "cap", "need")
COARSE_SHARE = 0.75  # coarse_voxel's default: this share of the median radius of the robot's moving spheres
MAX_DISTANCE_ABOVE = 0.3  # rad above gamma: the most any term's truncation grows to (max_distance default)
MINIMA = 3  # further minima per cloud with rows of their own (control/barrier.py nearby_minima)
LOOKAHEAD = 2.0  # s: the look-ahead's span; None: off
DEADLINE_SHARE = 0.8  # the default deadline_s is this share of dt: the rest of the period is the caller's


def _optional_positive(name: str, v, unit: str) -> None:
    if v is not None:
        check_number(name, v, True, unit)


def _weight(name: str, v):
    """A cost weight or speed limit as the YAML or the caller gives it -- None, a number, a diagonal or a
    matrix (lists, tuples or numpy) -- as nested tuples of floats (so the config compares and hashes), or
    an InvalidInputError. Its size, symmetry and sign are SafeMPC's to check (it knows the robot)."""
    if v is None:
        return None
    try:
        a = np.asarray(v)
    except ValueError as exc:  # ragged lists
        raise InvalidInputError(f"MPCConfig.{name} must be a number, a diagonal or a matrix, got {v!r}") from exc
    booleans = a.dtype.kind == "b" or any(isinstance(x, (bool, np.bool_)) for x in np.asarray(v, dtype=object).ravel())
    if booleans or a.dtype.kind not in "iuf" or a.ndim > 2 or a.size == 0:
        raise InvalidInputError(
            f"MPCConfig.{name} must be None, a number, a diagonal or a matrix of finite numbers, got {v!r}"
        )
    if not np.all(np.isfinite(a)):
        raise NonFiniteInputError(f"MPCConfig.{name} must hold finite numbers, got {v!r}")
    return float(a) if a.ndim == 0 else tuple(map(float, a)) if a.ndim == 1 else tuple(tuple(map(float, r)) for r in a)


@dataclass(frozen=True)
class MPCConfig:
    """``horizon`` H (states x_1..x_H); ``dt`` (s) the control period; ``gamma`` (rad) the barrier's margin;
    ``Q``, ``R`` the tracking and input weights (None: ``I`` and ``1e-3 I``; a number, a diagonal or a
    matrix); ``u_max`` (rad/s; None: the URDF's velocity limits; a number or one per joint);
    ``truncation_margin`` (rad) how far beyond where a term's row could first bind it is asked of the
    field; a cloud that moved since the last step is asked so too with ``moving_truncation="coarse"``, its
    closing speed also measured out to ``max_distance`` on a copy downsampled to ``coarse_voxel`` (m; None:
    0.75 of the median radius of the robot's moving spheres), ``"cap"`` asks it out to ``max_distance``
    itself, ``"need"`` as the others (docs/control.md, "Truncation"); ``max_distance`` (rad; None: ``gamma +
    0.3``, or ``gamma + 2 dt |u_max|`` where that is more) the most a term's truncation grows to;
    ``anticipation`` (s); ``minima`` further minima per cloud and their ``separation`` (m; None: the
    median radius of the robot's moving spheres); ``voxel`` (m; None: off) the cloud's downsampling;
    ``lookahead`` (s; None: off); ``deadline_s`` (s; None: ``0.8 dt``) the time a step may take before it
    returns the best safe answer it has (docs/control.md, "Deadline"); ``proximal``, ``slack_price``,
    ``max_iter``, ``stall_solver``: the QP's options (docs/control.md, "Options measured and left off")."""

    horizon: int = 10
    dt: float = 0.01
    gamma: float = GAMMA
    Q: object = None
    R: object = None
    u_max: object = None
    truncation_margin: float = TRUNCATION_MARGIN
    moving_truncation: str = "coarse"
    coarse_voxel: float | None = None
    max_distance: float | None = None
    anticipation: float = ANTICIPATION
    minima: int = MINIMA
    separation: float | None = None
    voxel: float | None = None
    lookahead: float | None = LOOKAHEAD
    deadline_s: float | None = None
    proximal: float = 0.0
    slack_price: float | None = None
    max_iter: int = MAX_ITER
    stall_solver: str | None = None

    def __post_init__(self) -> None:
        check_count("horizon", self.horizon, 1)
        check_number("dt", self.dt, True, "s")
        check_number("gamma", self.gamma, True, "rad")  # the paper's gamma > 0: at 0 phi may reach the boundary
        for key in ("Q", "R", "u_max"):
            object.__setattr__(self, key, _weight(key, getattr(self, key)))
        check_number("truncation_margin", self.truncation_margin, False, "rad")
        if self.moving_truncation not in MOVING_TRUNCATIONS:
            raise InvalidInputError(
                f"moving_truncation must be one of {', '.join(MOVING_TRUNCATIONS)}, got {self.moving_truncation!r}"
            )
        _optional_positive("coarse_voxel", self.coarse_voxel, "m")
        _optional_positive("max_distance", self.max_distance, "rad")
        check_number("anticipation", self.anticipation, False, "s")
        check_count("minima", self.minima, 0)
        _optional_positive("separation", self.separation, "m")
        _optional_positive("voxel", self.voxel, "m")
        _optional_positive("lookahead", self.lookahead, "s")
        _optional_positive("deadline_s", self.deadline_s, "s")
        check_number("proximal", self.proximal, False, "(rad/s)^-2")
        _optional_positive("slack_price", self.slack_price, "per rad/s")
        check_count("max_iter", self.max_iter, 1)
        if self.stall_solver is not None and self.stall_solver not in STALL_SOLVERS:
            raise InvalidInputError(
                f"stall_solver must be None or one of {', '.join(STALL_SOLVERS)}, got {self.stall_solver!r}"
            )

    @property
    def deadline(self) -> float:
        """``deadline_s``, or its default ``0.8 dt`` (s)."""
        return DEADLINE_SHARE * self.dt if self.deadline_s is None else float(self.deadline_s)

    @classmethod
    def from_dict(cls, doc: dict) -> "MPCConfig":
        if not isinstance(doc, dict):
            raise InvalidInputError(f"MPCConfig takes a mapping of keys to values, got {type(doc).__name__}")
        check_keys(cls, doc)
        return cls(**doc)

    @classmethod
    def from_yaml(cls, path: str | os.PathLike) -> "MPCConfig":
        return cls.from_dict(read_yaml_mapping(path, "MPC config"))

    def as_dict(self) -> dict:
        return asdict(self)

    def replace(self, **changes) -> "MPCConfig":
        """A copy with ``changes`` (validated again)."""
        check_keys(type(self), changes)
        return replace(self, **changes)


KEYWORDS = tuple(f.name for f in fields(MPCConfig))
