"""The paper's composite loss ``5 L_dist + 0.1 L_eikonal + 0.2 L_dir`` (§III-B), weights configurable
for the ablation (distance only / + magnitude / + direction / complete)."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from ..errors import InvalidInputError

_EPS = 1e-9


@dataclass(frozen=True)
class LossWeights:
    dist: float = 5.0
    eikonal: float = 0.1
    direction: float = 0.2

    @classmethod
    def ablation(cls, name: str) -> "LossWeights":
        """The paper's four loss rows: ``distance``, ``magnitude``, ``direction``, ``complete``."""
        table = {
            "distance": cls(5.0, 0.0, 0.0),
            "magnitude": cls(5.0, 0.1, 0.0),
            "direction": cls(5.0, 0.0, 0.2),
            "complete": cls(),
        }
        if name not in table:
            raise InvalidInputError(f"unknown loss variant '{name}': valid are {', '.join(table)}")
        return table[name]

    @property
    def needs_gradient(self) -> bool:
        return self.eikonal > 0 or self.direction > 0


def loss_terms(
    d_hat: torch.Tensor, g_hat: torch.Tensor | None, d: torch.Tensor, g: torch.Tensor
) -> dict[str, torch.Tensor]:
    """``d_hat, d (b,)``; ``g_hat, g (b, dof)``. Returns the three batch means (gradient terms are
    zero when ``g_hat`` is None). Label gradients of zero norm carry no direction: they are left out
    of ``L_dir``."""
    terms = {"dist": torch.mean((d_hat - d) ** 2)}
    if g_hat is None:
        zero = d_hat.new_zeros(())
        return {**terms, "eikonal": zero, "direction": zero}
    n_hat = g_hat.norm(dim=-1)
    n = g.norm(dim=-1)
    terms["eikonal"] = torch.mean((n_hat - 1.0) ** 2)
    valid = n > _EPS
    cos = (g_hat * g).sum(-1) / (n_hat * n).clamp_min(_EPS)
    terms["direction"] = torch.sum(torch.where(valid, (1.0 - cos) ** 2, 0.0)) / valid.sum().clamp_min(1)
    return terms


def total_loss(terms: dict[str, torch.Tensor], w: LossWeights) -> torch.Tensor:
    return w.dist * terms["dist"] + w.eikonal * terms["eikonal"] + w.direction * terms["direction"]
