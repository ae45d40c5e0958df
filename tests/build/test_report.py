"""build/report.py: ``verdict``, the warnings a user must read before trusting a field, on hand-made
``build.json`` documents (at and beside each threshold), and the report files written from one."""

import json

from cssdf.build.config import BuildConfig
from cssdf.build.report import USEFUL_MAE, verdict, write_report

MINIMAL = "the budget was too small for the data it needs: folders were raised to their minimum sizes"


def _doc(minimal=False, mae=None, epochs=()):
    st = {
        "spheres": {
            "status": "done",
            "seconds": 60.0,
            "outputs": {},
            "commands": ["cssdf spherize arm.urdf --out s.yaml"],
        }
    }
    st["data"] = {
        "status": "done",
        "seconds": 120.0,
        "outputs": {"plan": {"minimal": minimal, "pilot_rate_samples_per_s": 250.0, "rate_samples_per_s": 310.0}},
        "commands": [],
    }
    if epochs:
        phases = {
            f"phase{i}": {"epochs": e, "lr": 2e-3, "budget_s": 120.0, "val_mae": 0.05} for i, e in enumerate(epochs)
        }
        st["train"] = {"status": "done", "seconds": 300.0, "outputs": {"phases": phases}, "commands": []}
    if mae is not None:
        metrics = {"test_limits": {"field": {"mae": mae}, "network": {"mae": 2 * mae}}}
        st["ship"] = {"status": "done", "seconds": 30.0, "outputs": {"metrics": metrics}, "commands": []}
    return {"format": "cssdf-build/1", "stages": st}


def test_a_sound_build_has_no_warnings():
    assert verdict({"stages": {}}) == []
    assert verdict(_doc(mae=0.02, epochs=(30, 20, 10))) == []
    assert verdict(_doc(mae=USEFUL_MAE, epochs=(5,))) == []  # at the thresholds: not beyond them


def test_each_warning_alone():
    assert verdict(_doc(minimal=True)) == [MINIMAL]
    assert verdict(_doc(mae=0.1004)) == [
        "field MAE 0.100 rad within the limits exceeds 0.1: this field is loadable but not useful; "
        "rerun with a larger --budget-hours (the build resumes and trains on)"
    ]
    assert verdict(_doc(epochs=(2, 1, 1))) == ["only 4 training epochs fit in the budget"]  # summed over the phases
    assert verdict(_doc(epochs=(0, 0))) == []  # no epoch recorded yet: nothing to say


def test_every_warning_in_order():
    assert verdict(_doc(minimal=True, mae=0.35, epochs=(1,))) == [
        MINIMAL,
        "field MAE 0.350 rad within the limits exceeds 0.1: this field is loadable but not useful; rerun with a larger "
        "--budget-hours (the build resumes and trains on)",
        "only 1 training epochs fit in the budget",
    ]


def test_report_files_from_a_hand_made_record(tmp_path):
    cfg = BuildConfig(robot="arm.urdf", out=str(tmp_path), budget_hours=0.1)
    doc = _doc(minimal=True, epochs=(2,))
    md = write_report(tmp_path, cfg, doc, "cssdf build arm.urdf --out m")
    text = md.read_text()
    assert md == tmp_path / "report.md" and text.startswith(f"# Build report: `{tmp_path.name}`\n")
    assert "Budget 0.1 h; spent 8.0 min over every run of this folder." in text  # 60 + 120 + 300 s
    assert f"**Warning:** {MINIMAL}." in text and "**Warning:** only 2 training epochs fit in the budget." in text
    assert (
        "Labelling rate: 250 samples/s on a 1 000-sample pilot" in text
        and "310 samples/s on the validation folder" in text
    )
    assert "  - `cssdf spherize arm.urdf --out s.yaml`" in text
    rep = json.loads((tmp_path / "report.json").read_text())
    assert (
        rep["warnings"] == verdict(doc)
        and rep["config"] == cfg.to_dict()
        and rep["command"] == "cssdf build arm.urdf --out m"
    )
    assert rep["stages"] == doc["stages"]
