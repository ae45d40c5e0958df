"""Fixtures shared by the closed-loop tests."""

import pytest

import cssdf
from cssdf.experiments.mpc import make_runs, setting


@pytest.fixture(scope="package")
def planar_setup():
    """planar2's field, exact checker, the experiment's setting and three runs it draws (seed 5): the
    square placed across the arm's motion, so that tracking alone collides."""
    field = cssdf.load_field("planar2")
    checker = cssdf.ExactChecker(field.robot)
    st = setting("planar2")
    return field, checker, st, make_runs(field, checker, st, 3, seed=5)
