"""build/record.py: ``build.json`` resumes a folder made by the same robot and sphere set, refuses one made
by another (or a folder that is not a build's) before anything is written, counts each stage's wall time
also when it is interrupted, and is saved atomically."""

import json
import os
from types import SimpleNamespace

import pytest

from cssdf.build import record
from cssdf.build.record import RECORD, STAGES, BuildRecord
from cssdf.errors import FileFormatError

IDENTITY = {"robot": "arm", "urdf_sha256": "aa11", "srdf_sha256": None, "lock": {}, "spheres": "fitted"}


def test_a_new_folder_then_resumed(tmp_path):
    out = tmp_path / "models" / "arm"
    rec = BuildRecord(out, IDENTITY, {"budget_hours": 1.0})
    assert not out.exists()  # nothing written before the first save
    assert rec.doc == {"format": "cssdf-build/1", "identity": IDENTITY, "stages": {}, "config": {"budget_hours": 1.0}}
    rec.stage("spheres")["outputs"]["fit"] = {"spheres": 12}
    rec.stage("spheres")["seconds"] = 30.0
    rec.finish("spheres")
    rec.stage("data")["seconds"] = 90.0
    rec.save()
    assert json.loads((out / RECORD).read_text()) == rec.doc
    assert sorted(p.name for p in out.iterdir()) == [RECORD]  # no temporary file left beside it
    again = BuildRecord(out, IDENTITY, {"budget_hours": 2.0})  # the same command with a larger budget
    assert again.done("spheres") and not again.done("data") and not again.done("train")
    assert again.stage("spheres")["outputs"] == {"fit": {"spheres": 12}} and again.spent_s == 120.0
    assert again.doc["config"] == {"budget_hours": 2.0}  # the latest run's
    assert STAGES == ("spheres", "data", "train", "ship")
    # an empty folder is a new build too
    (tmp_path / "empty").mkdir()
    assert BuildRecord(tmp_path / "empty", IDENTITY, {}).doc["stages"] == {}


def test_timed_counts_an_interrupted_stage(tmp_path, monkeypatch):
    rec = BuildRecord(tmp_path / "b", IDENTITY, {})
    clock = iter([100.0, 102.5, 200.0, 201.25])
    monkeypatch.setattr(record, "time", SimpleNamespace(perf_counter=lambda: next(clock)))  # the stage's clock alone
    with pytest.raises(KeyboardInterrupt):
        with rec.timed("train") as stage:
            stage["outputs"]["phase"] = 1
            raise KeyboardInterrupt
    saved = json.loads((tmp_path / "b" / RECORD).read_text())
    assert saved["stages"]["train"] == {"status": "partial", "seconds": 2.5, "outputs": {"phase": 1}, "commands": []}
    with rec.timed("train"):
        pass
    assert rec.stage("train")["seconds"] == 3.75 and rec.spent_s == 3.75 and not rec.done("train")


def test_another_robots_folder_is_refused_unchanged(tmp_path):
    out = tmp_path / "arm"
    rec = BuildRecord(out, IDENTITY, {})
    rec.finish("spheres")
    before = (out / RECORD).read_bytes()
    other = {**IDENTITY, "robot": "ur5", "urdf_sha256": "bb22"}
    with pytest.raises(FileFormatError) as err:
        BuildRecord(out, other, {})
    assert str(err.value) == (
        f"{out} holds the build of robot 'arm' with other robot, urdf_sha256: use another --out "
        "folder (nothing was changed)"
    )
    with pytest.raises(FileFormatError, match=r"with other spheres: use another --out folder"):
        BuildRecord(out, {**IDENTITY, "spheres": "given: arm.spheres.yaml"}, {})
    assert (out / RECORD).read_bytes() == before


def test_folders_that_are_not_a_build_are_refused(tmp_path):
    stranger = tmp_path / "stranger"
    stranger.mkdir()
    (stranger / "notes.txt").write_text("mine")
    with pytest.raises(FileFormatError) as err:
        BuildRecord(stranger, IDENTITY, {})
    assert (
        str(err.value)
        == f"{stranger} is not empty and holds no {RECORD}: refusing to build into it (nothing was changed)"
    )
    assert sorted(p.name for p in stranger.iterdir()) == ["notes.txt"]
    other_format = tmp_path / "old"
    other_format.mkdir()
    (other_format / RECORD).write_text(json.dumps({"format": "cssdf-build/0", "identity": IDENTITY, "stages": {}}))
    with pytest.raises(FileFormatError) as err:
        BuildRecord(other_format, IDENTITY, {})
    assert str(err.value) == f"{other_format / RECORD} has format 'cssdf-build/0', expected 'cssdf-build/1'"
    (other_format / RECORD).write_text("{not json")
    with pytest.raises(FileFormatError, match=r"^build record .*build\.json is not valid JSON"):
        BuildRecord(other_format, IDENTITY, {})


def test_save_is_atomic(tmp_path, monkeypatch):
    """A save that fails before its rename (a full disk, a kill) leaves the last complete record."""
    out = tmp_path / "arm"
    rec = BuildRecord(out, IDENTITY, {})
    rec.finish("spheres")
    before = (out / RECORD).read_text()

    def fail(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", fail)
    rec.stage("data")["seconds"] = 5.0
    with pytest.raises(OSError, match="disk full"):
        rec.save()
    monkeypatch.undo()
    assert (out / RECORD).read_text() == before
    assert BuildRecord(out, IDENTITY, {}).done("spheres") and "data" not in json.loads(before)["stages"]
