"""What a user installs with pip works outside the checkout: the shipped benchmark data, the fields."""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

SCRIPT = r"""
import sys, pathlib
import numpy as np
import cssdf
from cssdf.scenes.benchmarks import scene_names
site = pathlib.Path(sys.argv[1]).resolve()
assert pathlib.Path(cssdf.__file__).resolve().is_relative_to(site), cssdf.__file__
assert "bookshelf_small" in scene_names() and len(scene_names()) == 7, scene_names()
scene = cssdf.Scene.benchmark("bookshelf_small")
assert len(scene) > 0 and len(scene.point_cloud(0.05)) > 100
problems = cssdf.load_problems("robometrics-demo")
assert len(problems) == 5
data = pathlib.Path(cssdf.__file__).parent / "scenes" / "data"
assert (data / "motion_bench_maker" / "LICENSE").is_file() and (data / "robometrics" / "LICENSE").is_file()
import numba
home = pathlib.Path(sys.argv[2]).resolve()
assert pathlib.Path(numba.config.CACHE_DIR).is_relative_to(home / ".cache" / "cssdf" / "numba"), numba.config.CACHE_DIR
field = cssdf.load_field("panda")
assert field.robot.dof == 7
field.engine = "torch"
d, g, i = field.query(field.robot.home.numpy(), scene.point_cloud(0.05))
import cssdf.build.evaluate, cssdf.build.pipeline, cssdf.data.ray_shards  # noqa: E401,F401
import cssdf.field.rules.culling, cssdf.field.engines.kernel  # noqa: E401,F401
ur5 = cssdf.load_field("ur5")  # a field made by cssdf build, shipped; its robot registered by name
assert ur5.robot.dof == 6 and ur5.robot.name == "ur5"
planar = cssdf.load_field("planar2")
planar.engine = "torch"
mpc = cssdf.SafeMPC(planar, horizon=2)  # OSQP from the installed dependencies
assert mpc.step(np.zeros(2), np.ones(2), None).shape == (2,)
assert "ompl:RRTConnect" in cssdf.planning.methods()
print("ok")
"""


@pytest.mark.timeout(900)
def test_wheel_installed_elsewhere(tmp_path):
    src = tmp_path / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copy(ROOT / name, src / name)
    shutil.copytree(ROOT / "src", src / "src", ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
    wheels, site, elsewhere = tmp_path / "wheels", tmp_path / "site", tmp_path / "elsewhere"
    elsewhere.mkdir()
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q"]
    subprocess.run(pip + ["wheel", "--no-deps", "-w", str(wheels), str(src)], check=True, cwd=tmp_path)
    (wheel,) = wheels.glob("cssdf-*.whl")
    subprocess.run(pip + ["install", "--no-deps", "--target", str(site), str(wheel)], check=True, cwd=tmp_path)
    # the kernels run as Python (they would compile here, minutes): importing them shows they are packaged, and
    # the cache folder they would compile into is the user's (the first lines of SCRIPT)
    env = {
        "PYTHONPATH": str(site),
        "NUMBA_DISABLE_JIT": "1",
        "PATH": "/usr/bin:/bin",
        "HOME": str(tmp_path),
    }
    out = subprocess.run(
        [sys.executable, "-c", SCRIPT, str(site), str(tmp_path)], cwd=elsewhere, env=env, capture_output=True, text=True
    )
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout.strip().endswith("ok")
    assert not list(elsewhere.iterdir())  # nothing written into the working folder
