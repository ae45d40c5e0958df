"""``cssdf build`` end to end on a tiny arm (two revolute joints, cylinder links), and its refusals."""

import json
import shutil
import warnings
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

import cssdf
from cssdf.build.config import BuildConfig
from cssdf.build.pipeline import build
from cssdf.errors import BudgetWarning, FileFormatError, InvalidInputError, MissingFileError, RobotModelError

URDF = Path(__file__).parent / "two_link.urdf"
TINY = dict(width=32, depth=1, workers=2, estimate_samples=500)


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """A whole build inside 18 s of budget: every stage, the spheres fitted."""
    out = tmp_path_factory.mktemp("build") / "two_link"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = build(BuildConfig(robot=str(URDF), out=str(out), budget_hours=0.005, **TINY), progress=False)
    BUDGET_WARNINGS[:] = [w for w in caught if issubclass(w.category, BudgetWarning)]
    return out, res


BUDGET_WARNINGS: list = []  # what the fixture's build warned about its budget


def test_a_too_small_budget_is_said_after_the_pilot(built):
    """18 s cannot buy the minimum folders: said once, as soon as the pilot's rate shows it (not at the end)."""
    out, res = built
    plan = json.loads((out / "build.json").read_text())["stages"]["data"]["outputs"]["plan"]
    assert plan["minimal"] is True and len(BUDGET_WARNINGS) == 1
    msg = str(BUDGET_WARNINGS[0].message)
    assert msg.startswith("the budget (0.005 h) is too small for the data this robot needs at the measured ")
    assert "the build will run over its budget" in msg
    assert any("too small" in w for w in res.warnings)


def test_build_writes_a_field_that_loads_with_its_robot(built):
    out, res = built
    assert res.field_path == out / "model.json" and res.report.exists()
    field = cssdf.load_field(str(out))  # the folder carries its robot (robots/bundle.py)
    assert field.robot.name == "two_link" and field.robot.dof == 2
    assert cssdf.load_robot(str(out)).description.spheres_sha256 == field.robot.description.spheres_sha256
    res_q = field.query(field.robot.home, torch.tensor([[0.5, 0.0, 0.2]]))
    assert torch.isfinite(res_q.distance).all() and torch.isfinite(res_q.gradient).all()


def test_report_card_holds_every_stage(built):
    out, res = built
    doc = json.loads((out / "report.json").read_text())
    st = doc["stages"]
    assert [k for k in st] == ["spheres", "data", "train", "ship"] and all(v["status"] == "done" for v in st.values())
    assert st["spheres"]["outputs"]["fit"]["max_protrusion_mm"] < 1.0
    assert st["spheres"]["outputs"]["check"]["missed"] == 0
    folders = st["data"]["outputs"]["folders"]
    assert {
        "train_limits",
        "train_extended",
        "val",
        "test_limits",
        "test_limits_balanced",
        "test_extended_balanced",
    } == set(folders)
    ship = st["ship"]["outputs"]
    assert ship["signs"]["missed"] == 0 and ship["signs"]["decided"] > 1000  # the certified-sign check
    for m in ship["metrics"].values():  # the field's boundary rates are 0 outside the shell on balanced sets
        assert np.isfinite(m["field"]["mae"])
    assert ship["metrics"]["test_limits_balanced"]["field"]["fnr"] == 0.0
    assert ship["latency"]["median_ms"] > 0
    text = res.report.read_text()
    for heading in (
        "## Sphere fit",
        "## Data",
        "## Training",
        "## Held-out metrics",
        "## Wall time per stage",
        "## Commands",
    ):
        assert heading in text
    assert (out / "curve.png").stat().st_size > 1000
    # 18 s cannot buy a useful field: the report says so (which warnings depends on the machine's
    # labelling rate: minimum folder sizes, too few epochs, a high MAE), and the field still loads (above)
    assert res.warnings and all(("minimum" in w) or ("not useful" in w) or ("epochs fit" in w) for w in res.warnings)
    assert text.count("**Warning:**") == len(res.warnings)


def test_rerun_resumes_without_redoing_work(built):
    out, _ = built
    before = json.loads((out / "build.json").read_text())["stages"]
    again = build(BuildConfig(robot=str(URDF), out=str(out), budget_hours=0.005, **TINY), progress=False)
    after = json.loads((out / "build.json").read_text())["stages"]
    assert (
        after["train"]["seconds"] == before["train"]["seconds"]
        and after["ship"]["seconds"] == before["ship"]["seconds"]
    )
    assert after["data"]["seconds"] - before["data"]["seconds"] < 5  # nothing regenerated
    assert again.field_path.exists()


def test_redo_ship_reruns_only_the_last_stage(built):
    out, _ = built
    before = json.loads((out / "build.json").read_text())["stages"]
    build(BuildConfig(robot=str(URDF), out=str(out), budget_hours=0.005, **TINY), progress=False, redo="ship")
    after = json.loads((out / "build.json").read_text())["stages"]
    assert after["train"]["seconds"] == before["train"]["seconds"]
    with pytest.raises(InvalidInputError, match="unknown stage 'fit'"):
        build(BuildConfig(robot=str(URDF), out=str(out), **TINY), redo="fit")


def test_a_folder_of_another_robot_is_refused_and_kept(built, tmp_path):
    out, _ = built
    other = tmp_path / "other.urdf"
    other.write_text(URDF.read_text().replace('upper="2.6"', 'upper="2.4"'))
    snapshot = (out / "build.json").read_bytes()
    with pytest.raises(FileFormatError, match="holds the build of robot 'two_link' with other urdf_sha256"):
        build(BuildConfig(robot=str(other), out=str(out), name="two_link", **TINY), progress=False)
    assert (out / "build.json").read_bytes() == snapshot
    stranger = tmp_path / "stranger"
    stranger.mkdir()
    (stranger / "notes.txt").write_text("mine")
    with pytest.raises(FileFormatError, match="not empty and holds no build.json"):
        build(BuildConfig(robot=str(URDF), out=str(stranger), **TINY), progress=False)
    assert sorted(p.name for p in stranger.iterdir()) == ["notes.txt"]


def test_given_sphere_file_and_data_of_another_sphere_set(built, tmp_path):
    """A data folder made with other spheres is never mixed in (the generator's manifest check)."""
    out, _ = built
    spheres = tmp_path / "s.yaml"
    shutil.copyfile(out / "spheres.yaml", spheres)
    with open(spheres, "a") as f:
        f.write("\n# edited\n")
    new = tmp_path / "two_link"
    new.mkdir()
    shutil.copytree(out / "data", new / "data")  # another sphere set's data, as if left there
    with pytest.raises(FileFormatError, match="not empty and holds no build.json"):
        build(BuildConfig(robot=str(URDF), out=str(new), spheres=str(spheres), **TINY), progress=False)


def _urdf_with(tmp_path, old, new, name):
    path = tmp_path / name
    path.write_text(URDF.read_text().replace(old, new, 1))
    return path


def test_bad_robots_and_budgets(tmp_path):
    prismatic = _urdf_with(tmp_path, 'type="revolute"', 'type="prismatic"', "prismatic.urdf")
    with pytest.raises(RobotModelError, match="shoulder are prismatic.*lock them"):
        build(BuildConfig(robot=str(prismatic), out=str(tmp_path / "p"), **TINY), progress=False)
    bare = tmp_path / "bare.urdf"
    text = URDF.read_text()
    while "<collision>" in text:
        a = text.index("<collision>")
        text = text[:a] + text[text.index("</collision>") + len("</collision>") :]
    bare.write_text(text)
    with pytest.raises(RobotModelError, match="no collision geometry"):
        build(BuildConfig(robot=str(bare), out=str(tmp_path / "b"), **TINY), progress=False)
    for bad in (0, -1.0, float("nan")):
        with pytest.raises(InvalidInputError, match="budget_hours must be a positive number"):
            BuildConfig(robot=str(URDF), out=str(tmp_path / "x"), budget_hours=bad)
    with pytest.raises(MissingFileError, match="sphere file"):
        build(
            BuildConfig(robot=str(URDF), out=str(tmp_path / "m"), spheres=str(tmp_path / "none.yaml"), **TINY),
            progress=False,
        )
    with pytest.raises(InvalidInputError, match="unknown BuildConfig keys: budget"):
        BuildConfig.from_dict({"robot": "x.urdf", "out": "o", "budget": 1})
    assert not (tmp_path / "p").exists() and not (tmp_path / "b").exists()  # refused before anything was written


def test_continuous_joint_is_built_as_documented(tmp_path):
    from cssdf.build.stages import check_joints

    cont = _urdf_with(
        tmp_path, '<joint name="elbow" type="revolute">', '<joint name="elbow" type="continuous">', "cont.urdf"
    )
    notes = check_joints(str(cont), {})
    assert notes == ["joint 'elbow' is continuous: modelled as revolute in [-pi, pi] (a seam at +-pi)"]


def test_cli_build_unreachable_ray_fails_fast(tmp_path, built):
    out, _ = built
    cmd = [
        sys.executable,
        "-m",
        "cssdf.cli",
        "build",
        str(URDF),
        "--out",
        str(tmp_path / "r"),
        "--spheres",
        str(out / "spheres.yaml"),
        "--ray",
        "127.0.0.1:9",
        "--budget-hours",
        "0.005",
        "--width",
        "16",
        "--depth",
        "1",
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=240)
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert "cssdf: error: Ray cluster at '127.0.0.1:9' cannot be reached" in proc.stderr


def test_shipped_ur5_field():
    """The field `cssdf build` made for the UR5 (results/model_ur5.md) loads by name with its registered robot."""
    field = cssdf.load_field("ur5")
    assert field.robot.name == "ur5" and field.robot.dof == 6
    assert field.meta["built"]["record"] == "build.json"
    home = field.robot.home
    far = field.query(home, torch.tensor([[1.2, 1.2, 1.3]])).distance  # a point the arm at home is far from
    sph = field.robot.spheres(home.double())[-1]
    near = field.query(home, sph[None, :3].float()).distance  # the centre of the last sphere: inside it
    assert float(near) < 0 < float(far)
