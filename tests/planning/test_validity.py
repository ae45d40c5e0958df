"""FieldValidity's motion check: probing every 4th coarse state first changes no answer."""

import numpy as np
import pytest

import cssdf
from cssdf.planning.validity import COARSE, PROBE_FROM, FieldValidity, _probe_order
from cssdf.robots.motion import densify
from cssdf.scenes.primitives import Circle
from cssdf.scenes.scene import scene_2d


@pytest.fixture(scope="module")
def validity():
    field = cssdf.load_field("planar2")
    cloud = scene_2d(
        [Circle(np.array([3.0, 1.5]), 0.7), Circle(np.array([-2.0, 3.5]), 0.9), Circle(np.array([0.5, -4.0]), 1.0)]
    ).point_cloud(0.1)
    return FieldValidity(field, cloud, 0.01)


def _reference(v: FieldValidity, a, b) -> bool:
    """The same rule asked in one call over every coarse state (no probe)."""
    coarse, _ = densify(np.stack([a, b]), COARSE)
    if not np.all((coarse >= v._lo) & (coarse <= v._hi)):
        return False
    cap = v.margin + 0.5 * COARSE
    d = v.clearance(coarse, cap=cap + 1e-4)
    if np.any(d < v.margin):
        return False
    near = d < cap
    k = np.flatnonzero(near[:-1] | near[1:])
    if not k.size:
        return True
    t = np.arange(1, 5)[None, :, None] / 5
    fine = (coarse[k, None] + t * (coarse[k + 1, None] - coarse[k, None])).reshape(-1, 2)
    return bool(v.states(fine).all())


def test_probe_order_covers_every_state_once():
    for n in (1, 2, PROBE_FROM - 1, PROBE_FROM, 17, 40):
        parts = _probe_order(n)
        assert len(parts) == (1 if n < PROBE_FROM else 2)
        assert np.array_equal(np.sort(np.concatenate(parts)), np.arange(n))


def test_probed_motion_check_gives_the_full_answer(validity):
    rng = np.random.default_rng(0)
    robot = validity.robot
    lo, hi = robot.lower.double().numpy(), robot.upper.double().numpy()
    answers = []
    for _ in range(60):
        a = rng.uniform(lo, hi)
        b = np.clip(a + rng.normal(0, 1.0, 2), lo, hi)
        answers.append((validity.motion(a, b), _reference(validity, a, b)))
    got, want = np.array(answers).T
    assert np.array_equal(got, want)
    assert want.any() and (~want).any()  # both kinds of motion were met
