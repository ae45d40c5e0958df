"""Checkpoints without pickle: ``<stem>.safetensors`` (weights) + ``<stem>.json`` (architecture,
normalisation, robot, sphere-file hash, dataset manifest hash, training config, metrics, and the
weights file's sha256 so a corrupt file is caught before it is used). Written atomically."""

from __future__ import annotations

import os
from pathlib import Path

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

from .._io import atomic_write_json, file_sha256, read_json
from ..errors import FileFormatError, MissingFileError
from ..robots.robot import check_robot
from .model import CSSDFNet, NetConfig

FORMAT = "cssdf-net/1"


def save_tensors(path: Path, tensors: dict[str, torch.Tensor]) -> str:
    """Atomic safetensors write; returns the file's sha256."""
    tmp = path.with_name(path.name + ".tmp")
    save_file({k: v.detach().contiguous().cpu() for k, v in tensors.items()}, str(tmp))
    os.replace(tmp, path)
    return file_sha256(path)


def load_tensors(path: Path, sha256: str | None) -> dict[str, torch.Tensor]:
    if not path.exists():
        raise MissingFileError(f"checkpoint weights {path} not found")
    if sha256 is not None and file_sha256(path) != sha256:
        raise FileFormatError(f"checkpoint weights {path} are corrupt (sha256 differs from its JSON)")
    try:
        return load_file(str(path))
    except (SafetensorError, OSError, ValueError) as exc:
        raise FileFormatError(f"checkpoint weights {path} cannot be read: {exc}") from exc


def _resolve(path: str | os.PathLike) -> tuple[Path, Path]:
    """A folder (holding ``model.json``), a ``.json`` or a ``.safetensors`` path -> (json, weights)."""
    path = Path(path)
    if path.is_dir():
        path = path / "model.json"
    if path.suffix == ".safetensors":
        path = path.with_suffix(".json")
    return path, path.with_suffix(".safetensors")


def save_checkpoint(path: str | os.PathLike, model: CSSDFNet, meta: dict) -> Path:
    """Writes ``model.safetensors`` + ``model.json`` (or ``<stem>.*``); returns the JSON path."""
    jpath, wpath = _resolve(path)
    jpath.parent.mkdir(parents=True, exist_ok=True)
    sha = save_tensors(wpath, model.state_dict())
    atomic_write_json(
        jpath, {"format": FORMAT, **meta, "net": model.cfg.to_dict(), "weights": wpath.name, "weights_sha256": sha}
    )
    return jpath


def read_meta(path: str | os.PathLike) -> dict:
    jpath, _ = _resolve(path)
    if not jpath.exists():
        raise MissingFileError(f"checkpoint {jpath} not found")
    meta = read_json(jpath, "checkpoint ")
    if not isinstance(meta, dict):
        raise FileFormatError(f"checkpoint {jpath} must be a JSON object, got {type(meta).__name__}")
    if meta.get("format") != FORMAT:
        raise FileFormatError(f"checkpoint {jpath} has format {meta.get('format')!r}, expected {FORMAT!r}")
    missing = [k for k, kind in (("robot", str), ("net", dict)) if not isinstance(meta.get(k), kind)]
    if missing:
        raise FileFormatError(
            f"checkpoint {jpath} lacks {', '.join(repr(k) for k in missing)} (the robot's name, the network's "
            "configuration): not a file cssdf train or cssdf build wrote"
        )
    return meta


def load_checkpoint(path: str | os.PathLike, robot=None) -> tuple[CSSDFNet, dict]:
    """Returns the model in eval mode and its JSON metadata; with ``robot``, refuses another robot's model."""
    jpath, _ = _resolve(path)
    meta = read_meta(jpath)
    if robot is not None:
        check_robot(meta, robot, f"checkpoint {jpath}")
    try:
        model = CSSDFNet(NetConfig.from_dict(meta["net"]))
    except (KeyError, TypeError) as exc:
        raise FileFormatError(f"checkpoint {jpath} has no valid 'net' section: {exc}") from exc
    state = load_tensors(jpath.with_name(meta.get("weights", jpath.stem + ".safetensors")), meta.get("weights_sha256"))
    try:
        model.load_state_dict(state)
    except RuntimeError as exc:
        raise FileFormatError(f"checkpoint {jpath}: weights do not match the architecture: {exc}") from exc
    return model.eval(), meta
