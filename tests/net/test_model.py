import numpy as np
import pytest
import torch

from cssdf.errors import InvalidInputError
from cssdf.net import CSSDFNet, NetConfig
from cssdf.net.model import positional_encoding


def test_paper_configuration(panda):
    cfg = NetConfig.for_robot(panda)
    assert (cfg.width, cfg.depth, cfg.dropout, cfg.batch_norm, cfg.residual) == (216, 5, 0.2, True, True)
    lo, hi = np.array(cfg.q_lower), np.array(cfg.q_upper)
    assert np.allclose(lo, np.minimum(-np.pi, panda.lower.numpy())) and np.allclose(
        hi, np.maximum(np.pi, panda.upper.numpy())
    )
    net = CSSDFNet(cfg)
    x = net.normalise(torch.cat([torch.tensor(cfg.q_lower), torch.tensor(cfg.p_upper)])[None])
    assert torch.allclose(x[0, :7], -torch.ones(7)) and torch.allclose(x[0, 7:], torch.ones(3))
    assert 200_000 < net.parameter_count() < 300_000


def test_encoding_layout():
    x = torch.tensor([[0.5, -0.25]])
    e = positional_encoding(x, 2)
    assert e.shape == (1, 10)
    assert torch.allclose(
        e[0, :5],
        torch.tensor(
            [0.5, np.sin(np.pi * 0.5), np.sin(2 * np.pi * 0.5), np.cos(np.pi * 0.5), np.cos(2 * np.pi * 0.5)]
        ).float(),
        atol=1e-6,
    )


def test_gradient_in_joint_units_matches_finite_differences(panda):
    torch.manual_seed(0)
    net = CSSDFNet(NetConfig.for_robot(panda)).double().eval()
    q = panda.sample_configurations(8, generator=torch.Generator().manual_seed(1)).double()
    p = torch.rand(8, 3, dtype=torch.float64) - 0.5
    _, g = net.distance_and_gradient(q, p)
    h = 1e-6
    fd = torch.stack([(net(q + h * e, p) - net(q - h * e, p)) / (2 * h) for e in torch.eye(7, dtype=torch.float64)], -1)
    assert torch.allclose(g, fd, atol=1e-7, rtol=1e-6)


@pytest.mark.parametrize(
    "bad, msg",
    [
        ({"width": 0}, "width >= 1"),
        ({"dropout": 1.0}, "0 <= dropout < 1"),
    ],
)
def test_config_errors(planar, bad, msg):
    with pytest.raises(InvalidInputError, match=msg):
        NetConfig.for_robot(planar, **bad)


def test_config_unknown_key(planar):
    doc = NetConfig.for_robot(planar).to_dict()
    with pytest.raises(InvalidInputError, match="unknown NetConfig keys: colour"):
        NetConfig.from_dict({**doc, "colour": 1})
