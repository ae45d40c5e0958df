import numpy as np
import pytest
import torch

from cssdf.errors import (
    DofMismatchError,
    MissingFileError,
    NonFiniteInputError,
    PointDimensionError,
    RobotModelError,
    ShapeError,
    UnknownRobotError,
)
from cssdf.field import DistanceField, load_field
from cssdf.net import CSSDFNet, NetConfig


@pytest.fixture(scope="module")
def panda_field(panda):
    torch.manual_seed(0)
    return DistanceField(CSSDFNet(NetConfig.for_robot(panda, width=32, depth=2)), panda)


def test_shapes_and_types(panda_field, panda):
    q = panda.home.numpy()
    pts = np.random.default_rng(0).uniform(-0.5, 0.5, (5, 3))
    d = panda_field.pointwise(q, pts)
    assert isinstance(d, np.ndarray) and d.shape == (5,)
    qb = torch.stack([panda.home, panda.home + 0.1]).double()
    d2 = panda_field.pointwise(qb, torch.as_tensor(pts))
    assert isinstance(d2, torch.Tensor) and d2.shape == (2, 5) and d2.dtype == torch.float64
    assert np.allclose(d2[0].numpy(), d, atol=1e-6)
    d3 = panda_field.pointwise(qb, torch.as_tensor(np.stack([pts, pts[::-1]])))
    assert torch.allclose(d3[1], d2[1].flip(0), atol=1e-6)
    assert panda_field.pointwise(qb, np.zeros((0, 3))).shape == (2, 0)


def test_points_beyond_the_bounds_are_the_virtual_point(panda_field, panda):
    q = panda.home.numpy()
    far = np.array([[5.0, 0.0, 0.0], [0.0, -9.0, 0.3]])
    d = panda_field.pointwise(q, far)
    dv = panda_field.pointwise(q, panda_field.virtual_point.numpy()[None])
    assert np.allclose(d, dv[0])


def test_point_inside_a_base_sphere_is_the_mount_unless_fixed_links(panda_field, panda):
    base = panda.sphere_body == -1
    assert base.any()
    c = panda.spheres(panda.home.numpy())[base.numpy()][0, :3]
    q = np.stack([panda.home.numpy(), panda.lower.numpy(), panda.upper.numpy() + 0.5])  # the last: outside the limits
    d_s = panda_field.query(q).distance  # the self term
    assert d_s[2] < 0
    assert np.all(
        panda_field.pointwise(q, c[None])[:, 0] > -panda_field.cap + 1e-3
    )  # default: not colliding everywhere
    assert panda_field.query_with_stats(q, c[None])[1].set_aside == 1
    panda_field.fixed_links = True
    try:
        d = panda_field.pointwise(q, c[None])[:, 0]
        assert np.allclose(d, np.where(d_s < 0, d_s, -panda_field.cap))  # eq. 3: max of two negatives
        assert panda_field.query_with_stats(q, c[None])[1].set_aside == 0
    finally:
        panda_field.fixed_links = False


@pytest.mark.parametrize(
    "q, pts, err, msg",
    [
        (np.zeros(6), np.zeros((2, 3)), DofMismatchError, "q has 6 joints, the robot has 7"),
        (np.zeros(7), np.zeros((2, 2)), PointDimensionError, "points are 2-D, the robot's workspace is 3-D"),
        (np.zeros((2, 7)), np.zeros((3, 4, 3)), ShapeError, "points has 3 point sets for 2 configurations"),
        (np.zeros(7), np.zeros(3), ShapeError, "points must have shape \\(N, 3\\) or \\(B, N, 3\\), got \\(3,\\)"),
        (np.full(7, np.nan), np.zeros((2, 3)), NonFiniteInputError, "q contains NaN or inf"),
        (np.zeros(7), np.array([[0.0, np.inf, 0.0]]), NonFiniteInputError, "points contains NaN or inf"),
    ],
)
def test_bad_input(panda_field, q, pts, err, msg):
    with pytest.raises(err, match=msg):
        panda_field.pointwise(q, pts)


def test_load_field_errors(tmp_path, planar_model, panda):
    with pytest.raises(UnknownRobotError, match="no pretrained field 'ur10': shipped are panda, planar2, ur5"):
        load_field("ur10")
    with pytest.raises(MissingFileError, match="not found"):
        load_field(str(tmp_path / "nothing" / "model.json"))
    with pytest.raises(RobotModelError, match="trained for robot 'planar2'"):
        load_field(planar_model.checkpoint, robot=panda)
    f = load_field(planar_model.checkpoint)
    assert f.robot.name == "planar2" and f.pointwise(np.zeros(2), np.ones((3, 2))).shape == (3,)


def test_pointwise_memory_is_bounded_and_time_linear():
    """Blocks of POINTWISE_PAIRS pairs: peak memory does not grow with B * N, time grows linearly.
    Measured in a fresh process (peak RSS is per process)."""
    import subprocess
    import sys

    code = r"""
import resource, time, numpy as np, torch, cssdf
torch.set_num_threads(2)
f = cssdf.load_field("planar2")
gen = torch.Generator().manual_seed(0)
pts = f.robot.workspace_bounds[0] + (f.robot.workspace_bounds[1] - f.robot.workspace_bounds[0]) * torch.rand(
    500, 2, generator=gen
)
f.pointwise(f.robot.sample_configurations(8, gen), pts)
rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
times = []
for B in (100, 400):
    q = f.robot.sample_configurations(B, gen)
    t = time.perf_counter(); d = f.pointwise(q, pts); times.append(time.perf_counter() - t)
    assert d.shape == (B, 500) and torch.isfinite(d).all()
rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print((rss1 - rss0) / 1024, times[1] / times[0])
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    grown_mib, ratio = map(float, out.stdout.split()[-2:])
    assert grown_mib < 150, grown_mib  # measured: 64 MiB in blocks, 219 MiB with the 2e5 pairs unblocked
    assert ratio < 4 * 1.5, ratio  # 4x the pairs


def test_warmup_prepares_the_kernels_and_says_so(capsys):
    field = load_field("planar2")
    dt = field.warmup()
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("cssdf: preparing the field's compiled CPU kernels") and out[1].startswith(
        "cssdf: kernels ready ("
    )
    assert dt >= 0 and field._compiled is not None  # the engine is built: the next query compiles nothing
    assert field.warmup(quiet=True) < 5.0 and capsys.readouterr().out == ""
