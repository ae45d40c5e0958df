"""Config dataclasses read from dicts/YAML: unknown keys are an error, never silently dropped."""

from __future__ import annotations

from dataclasses import fields

from .errors import InvalidInputError


def check_keys(cls: type, doc: dict) -> None:
    unknown = sorted(set(doc) - {f.name for f in fields(cls)})
    if unknown:
        raise InvalidInputError(f"unknown {cls.__name__} keys: {', '.join(unknown)}")
