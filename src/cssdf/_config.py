"""Config dataclasses read from dicts/YAML: unknown keys are an error, never silently dropped."""

from __future__ import annotations

from dataclasses import fields

from .errors import FileFormatError, InvalidInputError


def check_keys(cls: type, doc: dict) -> None:
    unknown = sorted(set(doc) - {f.name for f in fields(cls)})
    if unknown:
        raise InvalidInputError(f"unknown {cls.__name__} keys: {', '.join(unknown)}")


def meta_section(meta: dict, key: str, types: dict[str, type | tuple[type, ...]], what: str) -> dict | None:
    """``meta[key]`` of a model JSON checked to map some of ``types``' names to values of those types
    (``what`` says which in the error); None where the key is absent or empty."""
    doc = meta.get(key)
    if not doc:
        return None
    if not isinstance(doc, dict) or set(doc) - set(types) or not all(isinstance(v, types[k]) for k, v in doc.items()):
        raise FileFormatError(f"model JSON: '{key}' must map {what}, got {doc!r}")
    return doc
