"""``build.json``: what a build folder holds, stage by stage, so that rerunning the same command
resumes it, and a folder made for another robot or sphere set is refused before anything is written.

Each stage's record: ``status`` ("done" or "partial"), the wall ``seconds`` spent on it over every run
(an interrupted run's time counts against the budget too), its ``outputs`` (what the report shows)
and the ``commands`` that reproduce it one by one.
"""

from __future__ import annotations

import time
from contextlib import contextmanager
from pathlib import Path

from .._io import atomic_write_json, read_json
from ..errors import FileFormatError

RECORD = "build.json"
FORMAT = "cssdf-build/1"
STAGES = ("spheres", "data", "train", "ship")


class BuildRecord:
    def __init__(self, out: str | Path, identity: dict, config: dict) -> None:
        """``identity``: robot name, URDF / SRDF hashes, locked joints and the sphere source; a
        folder whose record says otherwise raises ``FileFormatError`` (nothing written)."""
        self.out = Path(out)
        self.path = self.out / RECORD
        if self.path.exists():
            self.doc = read_json(self.path, "build record ")
            if self.doc.get("format") != FORMAT:
                raise FileFormatError(f"{self.path} has format {self.doc.get('format')!r}, expected {FORMAT!r}")
            theirs = self.doc.get("identity", {})
            if theirs != identity:
                diff = sorted(k for k in set(theirs) | set(identity) if theirs.get(k) != identity.get(k))
                raise FileFormatError(
                    f"{self.out} holds the build of robot '{theirs.get('robot')}' with other "
                    f"{', '.join(diff)}: use another --out folder (nothing was changed)"
                )
        else:
            if self.out.exists() and any(self.out.iterdir()):
                raise FileFormatError(
                    f"{self.out} is not empty and holds no {RECORD}: refusing to build into it (nothing was changed)"
                )
            self.doc = {"format": FORMAT, "identity": identity, "stages": {}}
        self.doc["config"] = config  # the latest run's (the budget may be raised to continue)

    def save(self) -> None:
        atomic_write_json(self.path, self.doc)

    def stage(self, name: str) -> dict:
        return self.doc["stages"].setdefault(name, {"status": "partial", "seconds": 0.0, "outputs": {}, "commands": []})

    def done(self, name: str) -> bool:
        return self.doc["stages"].get(name, {}).get("status") == "done"

    @property
    def spent_s(self) -> float:
        return sum(s["seconds"] for s in self.doc["stages"].values())

    @contextmanager
    def timed(self, name: str):
        """Counts the stage's wall time into the record, also when it is interrupted."""
        rec = self.stage(name)
        t0 = time.perf_counter()
        try:
            yield rec
        finally:
            rec["seconds"] += time.perf_counter() - t0
            self.save()

    def finish(self, name: str) -> None:
        self.stage(name)["status"] = "done"
        self.save()


__all__ = ["BuildRecord", "RECORD", "STAGES"]
