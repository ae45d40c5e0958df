"""A robot on a stand: the links no joint moves are its mount, not checked against obstacles (MoveIt's
allowed-collision convention), in the field and in the exact checker; an option checks them."""

import numpy as np
import pytest
import torch

import cssdf
from cssdf.errors import InvalidInputError
from cssdf.geometry.checker import ExactChecker


@pytest.fixture(scope="module")
def problems():
    out = cssdf.load_problems("robometrics-demo")
    assert len(out) == 5 and all(any("stand" in o.name for o in p.scene.obstacles) for p in out)
    return out


def test_demo_starts_are_free_by_the_mesh_checker(panda, problems):
    mount_free, strict = ExactChecker(panda), ExactChecker(panda, fixed_links=True)
    for pr in problems:
        assert not bool(mount_free.scene_collision(pr.start, pr.scene)), pr.name
        assert float(mount_free.min_distance(pr.start, pr.scene)) > 0.05
        assert bool(strict.scene_collision(pr.start, pr.scene))  # the stand touches the base link's mesh
        cloud = pr.scene.point_cloud(0.03)
        assert not bool(mount_free.points_collision(pr.start, cloud))


def test_demo_starts_are_free_by_the_field_on_both_engines(problems):
    comp, ref = cssdf.load_field("panda"), cssdf.load_field("panda")
    comp.engine, ref.engine = "compiled", "torch"
    starts = np.stack([pr.start for pr in problems])
    for pr in problems:
        cloud = pr.scene.point_cloud(0.02)
        res, stats = comp.query_with_stats(pr.start, cloud)
        assert float(res.distance) > 0.3, (pr.name, float(res.distance))
        assert stats.set_aside > 0  # the stand's points inside the base link's spheres
        # the same cloud from every start, torch vs compiled: the mount rule is the same in both
        (a, sa), (b, sb) = comp.query_with_stats(starts, cloud), ref.query_with_stats(starts, cloud)
        assert np.abs(a.distance - b.distance).max() <= 1e-5 and np.array_equal(a.index, b.index)
        assert np.allclose(a.gradient, b.gradient, atol=1e-4) and sa.set_aside == sb.set_aside > 0
    for field in (comp, ref):
        field.fixed_links = True  # the strict convention: such points collide in every configuration
        res, stats = field.query_with_stats(problems[0].start, problems[0].scene.point_cloud(0.02))
        assert float(res.distance) == pytest.approx(-field.cap) and stats.set_aside == 0


def test_fixed_links_leave_other_clouds_unchanged():
    field = cssdf.load_field("panda")
    cloud = cssdf.Scene.benchmark("bookshelf_small").point_cloud(0.03)
    q = field.robot.sample_configurations(40, torch.Generator().manual_seed(3))
    a, stats = field.query_with_stats(q, cloud)
    field.fixed_links = True
    b = field.query(q, cloud)
    assert stats.set_aside == 0 and torch.equal(a.distance, b.distance) and torch.equal(a.gradient, b.gradient)
    with pytest.raises(InvalidInputError):
        field.fixed_links = "no"


def test_set_aside_count_twins_agree(panda):
    """The compiled count (CPU) and the torch one (any device) on the same points around the base."""
    from cssdf.groundtruth.everywhere import FixedLinkSpheres

    spheres = FixedLinkSpheres(panda)
    gen = torch.Generator().manual_seed(4)
    pts = (torch.rand(3, 4000, 3, generator=gen) - 0.5) * torch.tensor([0.5, 0.5, 0.4])
    n = spheres.count(pts)
    assert n > 100 and n == spheres._count_torch(pts)
    assert spheres.count(pts[:, :0]) == 0
