import numpy as np
import pytest
import torch

from cssdf import Scene
from cssdf.errors import DofMismatchError, InvalidInputError, NonFiniteInputError, PointDimensionError, ShapeError
from cssdf.field import DistanceField, load_field
from cssdf.net import CSSDFNet, NetConfig
from cssdf.scenes.benchmarks import scene_names

from tests.field.helpers import central_differences


@pytest.fixture(scope="module")
def field():
    return load_field("panda")


def _eq4(v: torch.Tensor) -> torch.Tensor:
    return torch.where((v < 0).all(1), v.max(1).values, v.min(1).values)


SCENES = scene_names()
FAST_SCENES = ("bookshelf_small", "table_pick")  # in make test; the rest: make test-slow (marker "slow")


@pytest.mark.parametrize(
    "scene_name", [n if n in FAST_SCENES else pytest.param(n, marks=pytest.mark.slow) for n in SCENES]
)
@pytest.mark.parametrize("engine, per_scene, spacing", [("torch", 100, 0.04), ("compiled", 150, 0.05)])
def test_culled_equals_full_on_benchmark_scenes(engine, per_scene, spacing, scene_name):
    field = load_field("panda")
    field.engine = engine  # "compiled" forces the kernel for the unculled query too (auto would use torch)
    k = SCENES.index(scene_name)
    pts = torch.as_tensor(Scene.benchmark(scene_name).point_cloud(spacing))
    q = field.robot.sample_configurations(per_scene, generator=torch.Generator().manual_seed(k))
    (full, full_stats), (cul, cul_stats) = (
        field.query_with_stats(q, pts, cull=False),
        field.query_with_stats(q, pts, cull=True),
    )
    if engine == "compiled":  # the kernel's row values do not depend on which rows run: bit for bit
        assert (
            torch.equal(full.distance, cul.distance)
            and torch.equal(full.gradient, cul.gradient)
            and torch.equal(full.index, cul.index)
        )
    else:  # equal up to float32 round-off (batched matmuls' blocking depends on how many pairs run)
        tol = 1e-6
        ok = (
            ((full.distance - cul.distance).abs() <= tol)
            & torch.isclose(full.gradient, cul.gradient, atol=10 * tol, rtol=10 * tol).all(1)
            & (full.index == cul.index)
        )
        assert (full.distance - cul.distance).abs().max() <= field.margin + tol
        assert int(ok.sum()) >= len(q) - 1, int(ok.sum())  # a tie within round-off may pick another point
    assert cul_stats.evaluated <= 0.5 * full_stats.evaluated, (cul_stats, full_stats)  # culling skips most pairs


def test_query_is_eq4_of_pointwise(field):
    pts = torch.rand(300, 3, generator=torch.Generator().manual_seed(3)) * 1.6 - 0.8
    q = field.robot.sample_configurations(10, generator=torch.Generator().manual_seed(5))
    res = field.query(q, pts)
    v = field.pointwise(q, pts)
    assert torch.allclose(res.distance, _eq4(v), atol=1e-6, rtol=0)
    rows = torch.arange(10)
    decided = res.index >= 0
    assert torch.allclose(v[rows[decided], res.index[decided]], res.distance[decided], atol=1e-6, rtol=0)


def test_gradient_matches_finite_differences(field):
    pts = torch.rand(400, 3, generator=torch.Generator().manual_seed(0)) * 1.6 - 0.8
    pts = pts[pts[:, 2] > 0.3]  # away from the base-fixed spheres (their points have no gradient)
    q = field.robot.sample_configurations(10, generator=torch.Generator().manual_seed(2)).double()
    res = field.query(q, pts)
    fd, idx = central_differences(field, q, pts, (1e-3, 5e-4))  # one query for every step
    # a kink within h (another deciding point, or eq. 3 / the bound switching) has no derivative
    smooth = (idx == res.index.numpy()[None, :, None, None]).all(axis=(0, 2, 3)) & (np.abs(fd[0] - fd[1]).max(1) < 2e-3)
    checked = int(smooth.sum())
    assert np.allclose(fd[1][smooth], res.gradient.numpy()[smooth], atol=2e-3)
    assert checked >= 4


def test_no_points_is_the_self_term(field):
    q = field.robot.home.numpy()
    a, b = field.query(q), field.query(q, np.zeros((0, 3)))
    far = field.query(q, np.array([[9.0, 9.0, 9.0]]))
    assert a.index == -1 and b.index == -1 and far.index == -1
    assert a.distance == b.distance == far.distance
    assert isinstance(a.distance, np.floating | float | np.ndarray) and a.gradient.shape == (7,)


def test_per_configuration_point_sets(field):
    q = field.robot.sample_configurations(3, generator=torch.Generator().manual_seed(1))
    sets = torch.rand(3, 50, 3, generator=torch.Generator().manual_seed(4)) - 0.5
    res = field.query(q, sets)
    for b in range(3):
        one = field.query(q[b], sets[b])
        assert torch.isclose(res.distance[b], one.distance) and torch.allclose(res.gradient[b], one.gradient, atol=1e-6)


def test_types_follow_the_input(field):
    q = field.robot.home
    r1 = field.query(q.numpy(), np.zeros((4, 3)) + 0.3)
    assert isinstance(r1.gradient, np.ndarray)
    r2 = field.query(q.double()[None], torch.zeros(4, 3) + 0.3)
    assert r2.distance.dtype == torch.float64 and r2.gradient.shape == (1, 7)
    assert field.query(q, grad=False).gradient is None


@pytest.mark.parametrize(
    "q, pts, err, msg",
    [
        (np.zeros(6), None, DofMismatchError, "q has 6 joints, the robot has 7"),
        (np.zeros(7), np.zeros((2, 2)), PointDimensionError, "points are 2-D, the robot's workspace is 3-D"),
        (np.zeros((2, 7)), np.zeros((3, 4, 3)), ShapeError, "points has 3 point sets for 2 configurations"),
        (np.full(7, np.inf), None, NonFiniteInputError, "q contains NaN or inf"),
        (np.zeros(7), np.array([[np.nan, 0.0, 0.0]]), NonFiniteInputError, "points contains NaN or inf"),
        (np.array(["a"] * 7), None, InvalidInputError, "q must be an array of real numbers, got dtype <U1"),
    ],
)
def test_bad_input(field, q, pts, err, msg):
    with pytest.raises(err, match=msg):
        field.query(q, pts)


def test_field_for_another_robot(planar):
    model = CSSDFNet(NetConfig.for_robot(planar, width=8, depth=1))
    import cssdf

    with pytest.raises(InvalidInputError, match="model has dof 2, dim 2; robot 'panda' has dof 7, dim 3"):
        DistanceField(model, cssdf.load_robot("panda"))
