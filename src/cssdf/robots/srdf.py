"""The parts of an SRDF cssdf uses: disabled collision pairs and named group states."""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import FileFormatError, MissingFileError


@dataclass(frozen=True)
class Srdf:
    disabled: set[frozenset[str]] = field(default_factory=set)
    states: dict[str, dict[str, float]] = field(default_factory=dict)


def read_srdf(path: str | os.PathLike | None) -> Srdf:
    if path is None:
        return Srdf()
    path = Path(path)
    if not path.is_file():
        raise MissingFileError(f"SRDF file not found: {path}")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise FileFormatError(f"SRDF file {path} is not valid XML: {exc}") from exc
    disabled = {frozenset((e.get("link1", ""), e.get("link2", ""))) for e in root.iter("disable_collisions")}
    states: dict[str, dict[str, float]] = {}
    for gs in root.iter("group_state"):
        values = states.setdefault(gs.get("name", ""), {})
        for j in gs.iter("joint"):
            try:
                values[j.get("name", "")] = float(j.get("value", "nan"))
            except ValueError as exc:
                raise FileFormatError(f"SRDF file {path}: group_state joint {j.get('name')} has a bad value") from exc
    return Srdf(disabled=disabled, states=states)
