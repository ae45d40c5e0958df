"""The MPC's geometric screen: its bounds are below the field's terms, and a query over the points it
keeps answers as over the whole cloud."""

import numpy as np
import pytest
import torch

import cssdf
from cssdf.control.screen import Screen
from cssdf.field import FAR
from cssdf.scenes.primitives import Box, Circle, Pose
from cssdf.scenes.scene import Scene, scene_2d


def _cases(name):
    field = cssdf.load_field(name)
    robot = field.robot
    q = robot.sample_configurations(24, torch.Generator().manual_seed(3)).double().numpy()
    if name == "planar2":
        clouds = [
            scene_2d([Circle(np.array([3.0, 2.0]), 0.4)]).point_cloud(0.05),
            scene_2d([Circle(np.array([-2.0, 5.0]), 0.5)]).point_cloud(0.05),
        ]
    else:
        box = Scene((Box(np.array([0.1, 0.1, 0.3]), Pose(position=np.array([0.45, 0.1, 0.45]))),), 3)
        clouds = [Scene.benchmark("table_pick").point_cloud(0.03), box.point_cloud(0.02)]
    return field, q, [c.astype(np.float32) for c in clouds]


@pytest.mark.parametrize("name", ["planar2", "panda"])
def test_bounds_are_certified_and_the_kept_points_answer_as_the_cloud(name):
    field, qs, clouds = _cases(name)
    screen = Screen(field.robot)
    tau = np.array([0.2, 0.25, 0.3])
    asked = dismissed = 0
    for q in qs:
        s = screen.bounds(q, clouds, tau)
        own = field.query(q, None)  # the self term, untruncated
        assert s.lower[0] <= float(own.distance) + 1e-6
        for c, cloud in enumerate(clouds):
            full = field.query(q, cloud, self_term=False)
            assert s.lower[1 + c] <= float(full.distance) + 1e-6  # a lower bound of the term
            whole = field.query(q, cloud, max_distance=float(tau[1 + c]), self_term=False)
            if s.lower[1 + c] >= tau[1 + c]:
                assert s.subset[c] is None and int(whole.index) == FAR
                dismissed += 1
                continue
            keep = s.subset[c]
            asked += 1
            if len(keep) == 0:
                assert int(whole.index) == FAR
                continue
            part = field.query(q, cloud[keep], max_distance=float(tau[1 + c]), self_term=False)
            assert float(part.distance) == pytest.approx(float(whole.distance), abs=1e-6)
            i = int(part.index)
            assert (i == FAR and int(whole.index) == FAR) or keep[i] == int(whole.index)
            if i != FAR:
                assert np.allclose(np.asarray(part.gradient), np.asarray(whole.gradient), atol=1e-5)
    assert asked >= 3 and dismissed >= 3  # both branches are exercised


def test_a_static_map_keeps_its_structure_and_a_changed_cloud_does_not():
    field = cssdf.load_field("planar2")
    screen = Screen(field.robot)
    a = scene_2d([Circle(np.array([3.0, 2.0]), 0.4)]).point_cloud(0.05).astype(np.float32)
    q, tau = np.zeros(2), np.full(2, 0.3)
    screen.bounds(q, [a], tau)
    kept = screen._kept[0]
    screen.bounds(q, [a.copy()], tau)  # the same content in another array: kept
    assert screen._kept[0] is kept
    moved = a + np.float32([0.01, 0.0])
    screen.bounds(q, [moved], tau)
    assert screen._kept[0] is not kept
    s = screen.bounds(q, [None], tau)  # nothing seen: no bound below inf
    assert s.lower[1] == np.inf and s.subset == [None]
    outside = np.array([np.pi + 0.5, 0.0])  # outside the joint limits: nothing certified
    s = screen.bounds(outside, [a], tau)
    assert s.lower[0] == -np.inf and s.lower[1] == 0 and len(s.subset[0]) == len(a)
