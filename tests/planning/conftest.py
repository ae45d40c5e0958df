import pytest

from cssdf.planning.problems import make_problems


@pytest.fixture(scope="session")
def planar_problems():
    """Six seeded planar2 planning problems (the experiment's draw, seed 11): each costs a 256 x 256 grid of
    exact checks to draw, so the planning tests share them."""
    return make_problems("planar2", 6, seed=11)
