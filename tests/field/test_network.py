import pytest
import torch

from cssdf.field.network import FastNet
from cssdf.net import CSSDFNet, NetConfig


@pytest.mark.parametrize(
    "over", [{}, {"activation": "silu", "batch_norm": False, "dropout": 0.0}, {"activation": "softplus"}]
)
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


@pytest.mark.parametrize(
    "over", [{}, {"activation": "silu", "batch_norm": False, "dropout": 0.0}, {"activation": "relu", "residual": False}]
)
def test_compiled_rows_match_fast_net(panda, over):
    """network.py's twins: ``evaluate_rows`` / ``row_gradient`` (numba) vs ``FastNet`` on the same rows."""
    import numpy as np

    from cssdf.field.engines.kernel import _q_features
    from cssdf.field.network import CHUNK, NetBuffers, evaluate_rows, row_gradient

    torch.manual_seed(1)
    model = CSSDFNet(NetConfig.for_robot(panda, **over)).eval()
    fast = FastNet(model)
    vp = torch.tensor(panda.cspace.virtual_point, dtype=torch.float32)
    net = fast.arrays(vp)
    q, pts = torch.randn(7), torch.rand(45, 3) - 0.5  # more rows than one chunk
    enc_q, fq = _q_features(q.numpy(), net)
    W, L, n = net.Wq_t.shape[1], net.Ws.shape[0], len(pts) + 1
    bufs = NetBuffers(
        *(
            np.empty(s, np.float32)
            for s in ((CHUNK, W), (L, CHUNK, W), (CHUNK, W), (L, CHUNK, W), (CHUNK, W), (net.Wp_t.shape[0],))
        )
    )
    rows = np.concatenate([[-1], np.arange(len(pts))]).astype(np.int64)
    raw = np.full(len(pts), np.nan, np.float32)
    d_virtual = evaluate_rows(rows, n, pts.numpy(), fq, net, bufs, True, np.empty(CHUNK, np.float32), raw)
    ref = fast.distance(fast.q_features(q[None]), fast.p_features(torch.cat([vp[None], pts]))[None])[0]
    assert abs(d_virtual - ref[0]) <= 1e-5 and np.allclose(raw, ref[1:].numpy(), atol=1e-5)
    g = np.empty(7, np.float32)
    row_gradient(bufs.Z0k, bufs.Zkk, 3, enc_q.reshape(7, -1)[:, 0].copy(), net, g)  # row 3: point 2
    _, g_ref = fast.distance_and_gradient(q[None], pts[2:3])
    assert np.allclose(g, g_ref[0].numpy(), atol=1e-4)
