"""Reading and writing sphere files: ``collision_spheres: {link: [{center: [x, y, z], radius: r}]}``.

The layout is cuRobo's (``franka_spheres.yml`` loads as is). Centres are in the link frame. Spheres with a
non-positive radius are cuRobo's way of disabling a slot and are skipped.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import yaml

from ..errors import FileFormatError, MissingFileError

LinkSpheres = dict[str, np.ndarray]  # link name -> (n, 4) rows of x, y, z, r


def read_spheres(path: str | os.PathLike) -> LinkSpheres:
    path = Path(path)
    if not path.is_file():
        raise MissingFileError(f"sphere file not found: {path}")
    try:
        doc = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise FileFormatError(f"sphere file {path} is not valid YAML: {exc}") from exc
    if not isinstance(doc, dict) or not isinstance(doc.get("collision_spheres"), dict):
        raise FileFormatError(f"sphere file {path} has no 'collision_spheres' mapping")
    out: LinkSpheres = {}
    for link, items in doc["collision_spheres"].items():
        rows = []
        for k, item in enumerate(items or []):
            try:
                c = [float(v) for v in item["center"]]
                r = float(item["radius"])
            except (KeyError, TypeError, ValueError) as exc:
                raise FileFormatError(
                    f"sphere file {path}: link '{link}' sphere {k} needs center [x, y, z] and radius"
                ) from exc
            if len(c) != 3 or not np.all(np.isfinite(c + [r])):
                raise FileFormatError(
                    f"sphere file {path}: link '{link}' sphere {k} needs a finite 3-D center and radius"
                )
            if r > 0:
                rows.append(c + [r])
        if rows:
            out[str(link)] = np.asarray(rows, dtype=np.float64)
    if not out:
        raise FileFormatError(f"sphere file {path} holds no sphere with a positive radius")
    return out


def write_spheres(path: str | os.PathLike, spheres: LinkSpheres, robot: str, comment: str = "") -> None:
    """Write atomically (temp file + rename) so that a killed run never leaves half a file."""
    doc = {
        "robot": robot,
        "collision_spheres": {
            link: [{"center": [round(float(v), 6) for v in row[:3]], "radius": round(float(row[3]), 6)} for row in rows]
            for link, rows in spheres.items()
        },
    }
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    header = "".join(f"# {line}\n" for line in comment.splitlines())
    tmp.write_text(header + yaml.safe_dump(doc, sort_keys=False, default_flow_style=None))
    os.replace(tmp, path)
