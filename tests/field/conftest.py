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


@pytest.fixture(scope="module")
def bookshelf_panda():
    """The panda on both engines, 60 self-collision-free configurations and the small bookshelf's 2 cm
    cloud (the truncation's and the obstacles-alone query's tests)."""
    import torch

    from cssdf import Scene

    cloud = torch.as_tensor(Scene.benchmark("bookshelf_small").point_cloud(0.02))
    comp, ref = load_field("panda"), load_field("panda")
    comp.engine, ref.engine = "compiled", "torch"
    q = comp.robot.sample_configurations(400, generator=torch.Generator().manual_seed(4))
    q = q[~torch.as_tensor(comp.robot.self_collision(q))][:60]
    return comp, ref, q, cloud
