"""The demo's printed comparisons are claims: the same computations, asserted."""

import numpy as np

from cssdf.experiments.demo import planar_cspace, scene_check
from cssdf.field import load_field


def test_planar_learned_vs_exact_is_the_shipped_error(planar):
    exact, learned, check = planar_cspace(planar, n=48)
    assert check.values["unknown"] == 0 and np.isfinite(exact).all()
    assert exact.min() > -3.0  # no -cap band: every collision here has a free configuration nearby
    shipped = load_field("planar2").meta["metrics"]["test"]["planar2_test"]["field"]["mae"]
    assert check.values["mae"] <= shipped + 0.01, (check.values["mae"], shipped)
    assert check.values["sign_agreement"] >= 0.99


def test_bookshelf_spheres_cover_the_meshes(panda):
    check = scene_check(panda, configs=120)
    assert check.values["mesh"] > 0 and check.values["mesh_only"] == 0
