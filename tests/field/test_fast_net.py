import pytest
import torch

from cssdf.field.fast_net import FastNet
from cssdf.net import CSSDFNet, NetConfig


@pytest.mark.parametrize("over", [{}, {"activation": "silu", "batch_norm": False, "dropout": 0.0}, {"activation": "softplus"}])
def test_fast_net_matches_the_module(panda, over):
    torch.manual_seed(0)
    model = CSSDFNet(NetConfig.for_robot(panda, **over))
    model.train()
    model(torch.randn(256, 7), torch.rand(256, 3))  # non-trivial batch-norm statistics to fold
    model.eval()
    fast = FastNet(model)
    q, p = torch.randn(4, 7), torch.rand(30, 3) - 0.5
    ref = model(q[:, None].expand(4, 30, 7).reshape(-1, 7), p[None].expand(4, 30, 3).reshape(-1, 3)).reshape(4, 30)
    got = fast.distance(fast.q_features(q), fast.p_features(p)[None])
    assert torch.allclose(got, ref.detach(), atol=1e-5)
    d1, g1 = fast.distance_and_gradient(q, p[:4])
    d2, g2 = model.distance_and_gradient(q, p[:4])
    assert torch.allclose(d1, d2.detach(), atol=1e-5) and torch.allclose(g1, g2, atol=1e-5)
