import pytest

from cssdf.field import load_field


@pytest.fixture(scope="module")
def fields():
    """Per shipped robot: the same field on the compiled engine and on the torch reference path."""
    out = {}
    for name in ("panda", "planar2"):
        comp, ref = load_field(name), load_field(name)
        comp.engine, ref.engine = "compiled", "torch"
        out[name] = comp, ref
    return out
