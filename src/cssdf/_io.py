"""File helpers shared by every layer that writes or checks files."""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import yaml

from .errors import FileFormatError, MissingFileError, UnwritablePathError


def file_sha256(path: str | os.PathLike) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """Temp file + rename (the folder made if missing): a reader never sees a half-written file."""
    atomic_write_bytes(path, text.encode())


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """``atomic_write_text`` for bytes."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def atomic_write_json(path: str | os.PathLike, doc: dict) -> None:
    atomic_write_text(path, json.dumps(doc, indent=2))


def read_json(path: str | os.PathLike, what: str = "") -> dict:
    """A JSON file's content; malformed JSON is a :class:`FileFormatError` naming the file."""
    try:
        return json.loads(Path(path).read_text())
    except json.JSONDecodeError as exc:
        raise FileFormatError(f"{what}{path} is not valid JSON: {exc}") from exc


def read_yaml(path: str | os.PathLike, what: str = "YAML file") -> object:
    """A YAML file's content: a missing file is a :class:`MissingFileError`, malformed YAML a
    :class:`FileFormatError`, each naming ``what`` and the path."""
    path = Path(path)
    if not path.is_file():
        raise MissingFileError(f"{what} not found: {path}")
    try:
        return yaml.safe_load(path.read_text())
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise FileFormatError(f"{what} {path} is not valid YAML: {exc}") from exc


def read_yaml_mapping(path: str | os.PathLike, what: str) -> dict:
    """A YAML file that must hold a mapping (a config): empty is ``{}``, anything else a FileFormatError."""
    doc = read_yaml(path, what)
    if doc is None:
        return {}
    if not isinstance(doc, dict):
        raise FileFormatError(f"{what} {path} must hold a mapping of keys to values, got {type(doc).__name__}")
    return doc


def writable_path(path: str | os.PathLike, what: str) -> Path:
    """``path`` as a Path, or an :class:`UnwritablePathError` when it cannot be written: checked before a
    command spends any time (a parent that is a regular file, a folder without write permission)."""
    path = Path(path)
    parent = path if path.is_dir() else path.parent
    probe = parent
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if probe.exists() and not probe.is_dir():
        raise UnwritablePathError(f"{what} {path}: {probe} is a file, not a folder")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise UnwritablePathError(f"{what} {path}: {probe} is not writable")
    try:  # the folders the command would make anyway (a virtual file system may refuse them)
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UnwritablePathError(f"{what} {path}: cannot make the folder {parent} ({exc.strerror or exc})") from exc
    if path.exists() and not os.access(path, os.W_OK):
        raise UnwritablePathError(f"{what} {path} exists and is not writable")
    return path
