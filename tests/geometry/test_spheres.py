"""The shipped Panda spheres are conservative; the fitter is conservative on a second arm; cuRobo file loads."""

import numpy as np

import cssdf
from cssdf.geometry.spherize import SphereFitConfig, evaluate_spheres, fit_link_spheres, link_hulls
from cssdf.robots.sphere_file import read_spheres
from cssdf.robots.urdf import example_robot_data_dir, load_urdf_model

from ..conftest import BENCH, shipped_data


def test_shipped_panda_spheres_are_conservative(panda):
    spheres = read_spheres(panda.description.spheres)
    reports = evaluate_spheres(panda.urdf_model, spheres, n=40000, seed=123)
    assert {r.link for r in reports} == set(spheres)
    for r in reports:
        assert r.max_protrusion_mm <= 1.0, r
    assert sum(r.count for r in reports) <= 70


def test_fitter_on_ur5_is_conservative():
    urdf = example_robot_data_dir() / "example-robot-data" / "robots" / "ur_description" / "urdf" / "ur5_robot.urdf"
    um = load_urdf_model(urdf)
    cfg = SphereFitConfig(budget=14, max_per_link=3, fit_samples=800, iterations=6)
    res = fit_link_spheres(um, cfg)
    assert res.count <= 14
    assert res.max_protrusion_mm <= 1.0
    # evaluate again on fresh samples: still covered
    assert max(r.max_protrusion_mm for r in evaluate_spheres(um, res.spheres, n=10000, seed=7)) <= 1.0


def test_curobo_reference_file_loads(tmp_path):
    ref = shipped_data(BENCH / "robometrics" / "franka_spheres.yml")
    robot = cssdf.load_robot("panda", spheres=ref)
    assert robot.num_spheres == sum(len(v) for v in read_spheres(ref).values())
    assert robot.spheres(robot.home).shape == (robot.num_spheres, 4)


def test_hull_frames_agree_with_link_frames(panda):
    """Hulls expressed in link frames sit where the sphere file expects: spheres cover their hull vertices."""
    hulls = link_hulls(panda.urdf_model)
    spheres = read_spheres(panda.description.spheres)
    for link, hs in hulls.items():
        v = np.concatenate([h.vertices for h in hs])
        s = spheres[link]
        depth = (np.linalg.norm(v[:, None] - s[None, :, :3], axis=-1) - s[None, :, 3]).min(1)
        assert depth.max() <= 1e-3


def test_cli_spherize_writes_a_loadable_conservative_file(tmp_path, capsys):
    from cssdf.cli import main

    urdf = example_robot_data_dir() / "example-robot-data" / "robots" / "ur_description" / "urdf" / "ur5_robot.urdf"
    cfg = tmp_path / "fit.yaml"
    cfg.write_text("budget: 14\nmax_per_link: 3\nfit_samples: 600\niterations: 5\n")
    out = tmp_path / "ur5.spheres.yaml"
    assert main(["spherize", str(urdf), "--out", str(out), "--config", str(cfg)]) == 0
    printed = capsys.readouterr().out
    assert "max protrusion" in printed and out.exists()
    assert out.read_text().startswith("# Fitted by: cssdf spherize")
    robot = cssdf.load_robot(str(urdf), spheres=out)
    assert robot.num_spheres <= 14
    bad = tmp_path / "bad.yaml"
    bad.write_text("budgit: 3\n")
    assert main(["spherize", str(urdf), "--out", str(out), "--config", str(bad)]) == 2
    assert "unknown keys ['budgit']" in capsys.readouterr().err
