import pytest
import torch

from cssdf.errors import InvalidInputError
from cssdf.net.loss import LossWeights, loss_terms, total_loss


def test_hand_made_cases():
    d_hat, d = torch.tensor([0.1, -0.2]), torch.tensor([0.0, 0.0])
    g_hat = torch.tensor([[2.0, 0.0], [0.0, -0.5]])  # norms 2 and 0.5
    g = torch.tensor([[1.0, 0.0], [0.0, 1.0]])  # cos 1 and -1
    t = loss_terms(d_hat, g_hat, d, g)
    assert torch.isclose(t["dist"], torch.tensor((0.01 + 0.04) / 2))
    assert torch.isclose(t["eikonal"], torch.tensor((1.0 + 0.25) / 2))
    assert torch.isclose(t["direction"], torch.tensor((0.0 + 4.0) / 2))
    w = LossWeights()
    assert (w.dist, w.eikonal, w.direction) == (5.0, 0.1, 0.2)
    assert torch.isclose(total_loss(t, w), 5 * t["dist"] + 0.1 * t["eikonal"] + 0.2 * t["direction"])


def test_zero_label_gradient_has_no_direction_term():
    t = loss_terms(
        torch.zeros(2), torch.tensor([[1.0, 0.0], [1.0, 0.0]]), torch.zeros(2), torch.tensor([[0.0, 0.0], [-1.0, 0.0]])
    )
    assert torch.isclose(t["direction"], torch.tensor(4.0))  # only the second sample, cos = -1


def test_ablation_variants():
    assert LossWeights.ablation("distance") == LossWeights(5.0, 0.0, 0.0)
    assert not LossWeights.ablation("distance").needs_gradient
    assert LossWeights.ablation("magnitude").eikonal == 0.1 and LossWeights.ablation("magnitude").direction == 0.0
    with pytest.raises(
        InvalidInputError, match="unknown loss variant 'x': valid are distance, magnitude, direction, complete"
    ):
        LossWeights.ablation("x")
