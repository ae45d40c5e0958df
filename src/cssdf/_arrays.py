"""Conversion and validation of array arguments at public boundaries.

Public functions accept numpy or torch and answer in the caller's type: numpy in -> numpy out, torch in
-> torch out. Floats stay float64 when given as float64; everything else becomes float32.

One rule for values on every entry: an array must hold finite real numbers within float32's range
(``|x| <= FLOAT32_MAX``), since the field and its kernels compute in float32; NaN, inf and a finite
float64 value that float32 would turn into inf are a ``NonFiniteInputError`` naming the argument.
Tensors on the ``meta`` device (no data) are refused; a tensor that requires grad keeps it (the robot's
sphere functions are differentiable), and a caller that needs numpy detaches.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from .errors import DofMismatchError, InvalidInputError, NonFiniteInputError, PointDimensionError, ShapeError

FLOAT32_MAX = float(np.finfo(np.float32).max)  # ~3.4e38: beyond it a float32 cast gives inf


@dataclass(frozen=True)
class ArrayKind:
    """How to give a result back: as numpy or torch, squeezing a batch axis the caller did not pass."""

    is_numpy: bool
    squeeze: bool
    device: torch.device

    def out(self, x: torch.Tensor) -> Any:
        if self.squeeze:
            x = x[0]
        if self.is_numpy:
            return x.detach().cpu().numpy()
        return x


def _float_dtype(x: Any) -> torch.dtype:
    dt = x.dtype if isinstance(x, (np.ndarray, torch.Tensor)) else None
    return torch.float64 if dt in (np.float64, torch.float64) else torch.float32


def _stacked(x: list | tuple, name: str) -> Any:
    """A sequence of arrays / tensors (a horizon's states, per-configuration point sets) stacked, or a
    typed error when its members disagree in kind, dtype or device (numpy would upcast or fail deep inside)."""
    kinds = {
        (type(v).__name__, str(v.dtype), str(getattr(v, "device", "cpu")))
        for v in x
        if isinstance(v, (np.ndarray, torch.Tensor))
    }
    if not kinds:
        return x
    if len(kinds) > 1 or any(not isinstance(v, (np.ndarray, torch.Tensor)) for v in x):
        found = ", ".join(sorted(f"{k} {d} on {dev}" for k, d, dev in kinds))
        raise InvalidInputError(
            f"{name} mixes arrays of different kinds, dtypes or devices ({found}): "
            "give one array, or members of one dtype and device"
        )
    try:
        return torch.stack(list(x)) if isinstance(x[0], torch.Tensor) else np.stack(x)
    except (RuntimeError, ValueError) as exc:
        raise ShapeError(f"{name} members have different shapes: {exc}") from exc


def as_tensor(x: Any, name: str) -> tuple[torch.Tensor, bool]:
    """``x`` as a float tensor (no copy for float torch input) and whether it came as numpy."""
    if isinstance(x, (list, tuple)) and x:
        x = _stacked(x, name)
    if isinstance(x, torch.Tensor):
        if x.dtype.is_complex or x.dtype == torch.bool:
            raise InvalidInputError(f"{name} must be an array of real numbers, got dtype {x.dtype}")
        if x.device.type == "meta":
            raise InvalidInputError(
                f"{name} is a tensor on the meta device (no data): give it on the field's device (cpu)"
            )
        t = x if x.dtype in (torch.float32, torch.float64) else x.to(torch.float32)
        return t, False
    try:
        arr = np.asarray(x)
    except Exception as exc:  # ragged lists and the like
        raise InvalidInputError(f"{name} must be an array of numbers, got {type(x).__name__}") from exc
    # real numbers only: a complex q would lose its imaginary part silently, a boolean one is a mask
    if not (np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.floating)):
        raise InvalidInputError(f"{name} must be an array of real numbers, got dtype {arr.dtype}")
    return torch.as_tensor(arr, dtype=_float_dtype(arr)), True


def check_finite(t: torch.Tensor, name: str) -> None:
    """NaN, inf, or (float64) a value float32 would turn into inf: ``NonFiniteInputError`` naming ``name``."""
    # numpy on the CPU: a small query's check costs ~2 us there, ~14 us through torch's dispatcher
    ok = np.isfinite(t.detach().numpy()).all() if t.device.type == "cpu" else torch.isfinite(t).all()
    if not bool(ok):
        raise NonFiniteInputError(f"{name} contains NaN or inf")
    if t.dtype == torch.float64 and t.numel():
        check_float32_range(t.detach().cpu().numpy(), name)


def check_float32_range(a: np.ndarray, name: str) -> None:
    """Finite ``a`` (float64) whose largest magnitude overflows float32: ``NonFiniteInputError``."""
    if a.size and a.dtype == np.float64:
        big = float(np.abs(a).max())
        if big > FLOAT32_MAX:
            raise NonFiniteInputError(
                f"{name} holds {big:.3g}, beyond float32's range (|x| <= {FLOAT32_MAX:.3g}) in which "
                "cssdf computes: it would become inf"
            )


def as_configurations(q: Any, dof: int, name: str = "q") -> tuple[torch.Tensor, ArrayKind]:
    """Validate ``q: (dof,)`` or ``(B, dof)``; return ``(B, dof)`` and how to shape the answer."""
    t, is_numpy = as_tensor(q, name)
    if t.ndim not in (1, 2):
        raise ShapeError(f"{name} must have shape (dof,) or (B, dof), got {tuple(t.shape)}")
    if t.shape[-1] != dof:
        raise DofMismatchError(f"{name} has {t.shape[-1]} joints, the robot has {dof}")
    check_finite(t, name)
    kind = ArrayKind(is_numpy=is_numpy, squeeze=t.ndim == 1, device=t.device)
    return (t[None] if t.ndim == 1 else t), kind


def as_points(p: Any, dim: int, name: str = "points") -> tuple[torch.Tensor, bool]:
    """Validate ``points: (N, dim)``; return the tensor and whether it came as numpy."""
    t, is_numpy = as_tensor(p, name)
    if t.ndim != 2:
        raise ShapeError(f"{name} must have shape (N, {dim}), got {tuple(t.shape)}")
    if t.shape[-1] != dim:
        raise PointDimensionError(f"{name} are {t.shape[-1]}-D, the robot's workspace is {dim}-D")
    check_finite(t, name)
    return t, is_numpy


def contiguous_f32(t: Any) -> np.ndarray:
    """A tensor or array as a C-contiguous, writable float32 numpy array on the CPU (what the compiled
    kernels take: numba types read-only or strided arrays apart)."""
    return np.array(torch.as_tensor(t).detach().cpu().numpy(), dtype=np.float32, order="C")


def real_array(x: Any, name: str, what: str, keep_float32: bool = False) -> np.ndarray:
    """``x`` (numpy, torch or nested numbers) as a float64 numpy array (float32 kept as it is with
    ``keep_float32``: a cloud is not copied), or an InvalidInputError saying ``name`` must be ``what``:
    None, strings, booleans, complex numbers and meta tensors are refused, never cast."""
    if isinstance(x, torch.Tensor) and x.device.type == "meta":
        raise InvalidInputError(f"{name} is a tensor on the meta device (no data)")
    if x is None or isinstance(x, (str, bytes, dict, bool)):
        raise InvalidInputError(f"{name} must be {what}, got {x!r:.60}")
    try:
        arr = np.asarray(x.detach().cpu().numpy() if isinstance(x, torch.Tensor) else x)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name} must be {what}, got {type(x).__name__}") from exc
    if not (np.issubdtype(arr.dtype, np.floating) or np.issubdtype(arr.dtype, np.integer)):
        raise InvalidInputError(f"{name} must be {what} (real numbers), got dtype {arr.dtype}")
    return arr if keep_float32 and arr.dtype == np.float32 else arr.astype(np.float64, copy=False)


def joint_vector(x: Any, dof: int, name: str) -> np.ndarray:
    """One configuration ``(dof,)`` as float64 numpy (a planner's start, a controller's state), or the
    typed error: not numbers, the wrong shape or number of joints, NaN or inf."""
    a = real_array(x, name, f"an array of {dof} joint values")
    if a.ndim != 1:
        raise ShapeError(f"{name} must have shape ({dof},), got {a.shape}")
    if a.shape[0] != dof:
        raise DofMismatchError(f"{name} has {a.shape[0]} joint values, the robot has {dof}")
    if not np.all(np.isfinite(a)):
        raise NonFiniteInputError(f"{name} holds NaN or inf: {a}")
    check_float32_range(a, name)
    return a


def check_number(name: str, v: Any, strict: bool, unit: str) -> None:
    """``v`` a finite real number, ``> 0`` (``strict``) or ``>= 0``, else InvalidInputError."""
    if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v) or (v <= 0 if strict else v < 0):
        raise InvalidInputError(f"{name} must be a finite number {'>' if strict else '>='} 0 ({unit}), got {v!r}")


def check_count(name: str, v: Any, least: int) -> None:
    """``v`` an int (not a bool) ``>= least``, else InvalidInputError."""
    if isinstance(v, bool) or not isinstance(v, numbers.Integral) or v < least:
        raise InvalidInputError(f"{name} must be an int >= {least}, got {v!r}")
