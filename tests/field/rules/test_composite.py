"""rules/composite.py: eq. 3 with the bounds and eq. 4, torch vs numba on the same values."""

import numpy as np
import torch

from cssdf.field.rules.composite import SELF, eq4_nb, reduce_eq4, rule_nb, rule_values

CAP = 7.5


def _values(n: int, seed: int):
    gen = torch.Generator().manual_seed(seed)
    pick = lambda *vals: torch.tensor(vals)[torch.randint(len(vals), (n,), generator=gen)]  # noqa: E731
    d_s = pick(-0.4, -0.01, 0.0, 0.2, 1.0)
    raw = (torch.rand(n, generator=gen) - 0.5) * 3
    lb = torch.where(torch.rand(n, generator=gen) < 0.5, torch.rand(n, generator=gen), torch.zeros(n))
    ub = torch.where(
        (lb == 0) & (torch.rand(n, generator=gen) < 0.5), -torch.rand(n, generator=gen) * 10, torch.zeros(n)
    )
    return d_s, raw, lb, ub


def test_rule_twins_agree():
    d_s, raw, lb, ub = _values(4000, 0)
    for margin in (0.0, 0.05):
        ours = rule_values(d_s, raw, lb, ub, margin, CAP)
        twin = np.array(
            [
                rule_nb(np.float32(a), np.float32(b), np.float32(c), np.float32(d), margin, np.float32(-CAP))
                for a, b, c, d in zip(d_s.numpy(), raw.numpy(), lb.numpy(), ub.numpy())
            ]
        )
        assert np.array_equal(ours.numpy(), twin)
    assert (rule_values(d_s, raw, lb, ub, 0.0, CAP) >= -CAP).all()  # never below -cap (UB can be far beyond it)


def test_eq4_twins_agree():
    gen = torch.Generator().manual_seed(1)
    vals = (torch.rand(300, 12, generator=gen) - 0.7) * 2
    vals[::3] = -vals[::3].abs()  # every value negative: eq. 4 takes the max
    vals[1::5, 4] = float("inf")  # culled points
    d_s = vals[:, 7].clone()
    d_s[::2] = 0.5  # the self term elsewhere
    dist, idx = reduce_eq4(vals, d_s)
    for b in range(len(vals)):
        d, i = eq4_nb(vals[b].numpy(), np.float32(d_s[b]))
        assert d == dist[b] and i == idx[b], b
    assert (idx == SELF).any() and (idx >= 0).any()
    assert eq4_nb(np.zeros(0, np.float32), np.float32(0.3)) == (np.float32(0.3), SELF)
