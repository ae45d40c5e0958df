"""File helpers shared by every layer that writes or checks files."""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path


def file_sha256(path: str | os.PathLike) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """Temp file + rename (the folder made if missing): a reader never sees a half-written file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def atomic_write_json(path: str | os.PathLike, doc: dict) -> None:
    atomic_write_text(path, json.dumps(doc, indent=2))


def read_json(path: str | os.PathLike, what: str = "") -> dict:
    """A JSON file's content; malformed JSON is a :class:`FileFormatError` naming the file."""
    from .errors import FileFormatError

    try:
        return json.loads(Path(path).read_text())
    except json.JSONDecodeError as exc:
        raise FileFormatError(f"{what}{path} is not valid JSON: {exc}") from exc
