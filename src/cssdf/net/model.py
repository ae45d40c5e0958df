"""CSSDF-Net (paper §III-B): x = [q; p] -> min-max normalisation -> positional encoding -> residual MLP.

The network takes raw joint angles (rad) and points (m): the normalisation is part of the module, so the
gradient with respect to q that autograd returns is already in joint units (the paper's "inverse
transform of the gradient via the chain rule").

Layer layout (the paper's words "5-layer MLP, 216 neurons, identity residual connections, ReLU, batch
normalisation, dropout 0.2" leave the exact wiring open; our decision):
    h0 = ReLU(BN(W_in enc(x)))                       (input projection, 216 wide)
    h_k = h_{k-1} + Dropout(ReLU(BN(W_k h_{k-1})))    k = 1..depth (depth = 5 by default)
    d   = w_out . h_depth + b_out                     (radians)
The encoding acts on each input coordinate separately, so the first layer splits into a q-part and a
p-part (the query engine evaluates the q-part once per configuration).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
import torch
from torch import nn

from .._config import check_keys
from ..errors import InvalidInputError


ACTIVATIONS = {
    "relu": torch.relu,
    "silu": nn.functional.silu,
    "softplus": lambda x: nn.functional.softplus(x, beta=10.0),
}


@dataclass(frozen=True)
class NetConfig:
    dof: int
    dim: int
    q_lower: tuple[float, ...]  # extended joint limits [min(-pi, q_min), max(pi, q_max)]
    q_upper: tuple[float, ...]
    p_lower: tuple[float, ...]  # the robot's workspace bounds
    p_upper: tuple[float, ...]
    width: int = 216
    depth: int = 5
    frequencies: int = 4  # positional encoding: sin/cos(2^k pi x), k < frequencies, plus x itself
    dropout: float = 0.2
    batch_norm: bool = True
    residual: bool = True
    activation: str = "relu"  # the paper's ReLU; "silu" / "softplus" give a smooth field (smooth gradients)

    def __post_init__(self) -> None:
        if self.dof < 1 or self.dim not in (2, 3):
            raise InvalidInputError(f"NetConfig needs dof >= 1 and dim 2 or 3, got dof={self.dof}, dim={self.dim}")
        for name, n in (("q_lower", self.dof), ("q_upper", self.dof), ("p_lower", self.dim), ("p_upper", self.dim)):
            if len(getattr(self, name)) != n:
                raise InvalidInputError(f"NetConfig.{name} must have {n} entries, got {len(getattr(self, name))}")
        if self.activation not in ACTIVATIONS:
            raise InvalidInputError(f"unknown activation '{self.activation}': valid are {', '.join(ACTIVATIONS)}")
        if self.width < 1 or self.depth < 0 or self.frequencies < 0 or not 0.0 <= self.dropout < 1.0:
            raise InvalidInputError("NetConfig: width >= 1, depth >= 0, frequencies >= 0 and 0 <= dropout < 1 required")

    @classmethod
    def for_robot(cls, robot, **overrides) -> "NetConfig":
        lo, hi = robot.cspace.extended_lower, robot.cspace.extended_upper
        wlo, whi = robot.workspace_bounds
        return cls(
            dof=robot.dof,
            dim=robot.workspace_dim,
            q_lower=tuple(map(float, lo)),
            q_upper=tuple(map(float, hi)),
            p_lower=tuple(map(float, wlo)),
            p_upper=tuple(map(float, whi)),
            **overrides,
        )

    @classmethod
    def from_dict(cls, doc: dict) -> "NetConfig":
        check_keys(cls, doc)
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in doc.items()})

    def to_dict(self) -> dict:
        return asdict(self)

    @property
    def encoded_width(self) -> int:
        return (self.dof + self.dim) * (1 + 2 * self.frequencies)


def positional_encoding(x: torch.Tensor, frequencies: int) -> torch.Tensor:
    """``x (..., n)`` in [-1, 1] -> ``(..., n (1 + 2 F))`` ordered per coordinate: [x, sin, cos, ...]."""
    if frequencies == 0:
        return x
    scale = math.pi * 2.0 ** torch.arange(frequencies, dtype=x.dtype, device=x.device)
    ang = x[..., None] * scale  # (..., n, F)
    return torch.cat([x[..., None], torch.sin(ang), torch.cos(ang)], -1).flatten(-2)


class _Block(nn.Module):
    def __init__(self, n_in: int, n_out: int, cfg: NetConfig, dropout: bool) -> None:
        super().__init__()
        self.linear = nn.Linear(n_in, n_out)
        self.norm = nn.BatchNorm1d(n_out) if cfg.batch_norm else nn.Identity()
        self.drop = nn.Dropout(cfg.dropout) if dropout and cfg.dropout > 0 else nn.Identity()
        self.act = ACTIVATIONS[cfg.activation]

    def forward(self, h: torch.Tensor) -> torch.Tensor:
        return self.drop(self.act(self.norm(self.linear(h))))


class CSSDFNet(nn.Module):
    """``forward(q (B, dof), p (B, dim)) -> d (B,)`` in radians."""

    def __init__(self, cfg: NetConfig) -> None:
        super().__init__()
        self.cfg = cfg
        lo = torch.tensor(cfg.q_lower + cfg.p_lower, dtype=torch.float32)
        hi = torch.tensor(cfg.q_upper + cfg.p_upper, dtype=torch.float32)
        self.register_buffer("x_centre", (hi + lo) / 2)
        self.register_buffer("x_half_range", (hi - lo) / 2)
        self.stem = _Block(cfg.encoded_width, cfg.width, cfg, dropout=False)
        self.blocks = nn.ModuleList(_Block(cfg.width, cfg.width, cfg, dropout=True) for _ in range(cfg.depth))
        self.head = nn.Linear(cfg.width, 1)

    def normalise(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.x_centre) / self.x_half_range

    def forward(self, q: torch.Tensor, p: torch.Tensor) -> torch.Tensor:
        x = self.normalise(torch.cat([q, p], -1))
        h = self.stem(positional_encoding(x, self.cfg.frequencies))
        for block in self.blocks:
            h = h + block(h) if self.cfg.residual else block(h)
        return self.head(h).squeeze(-1)

    def distance_and_gradient(
        self, q: torch.Tensor, p: torch.Tensor, create_graph: bool = False
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """``d (B,)`` and ``dd/dq (B, dof)`` in joint units (autograd; the query engine has a faster path)."""
        with torch.enable_grad():
            q = q.detach().requires_grad_(True) if not q.requires_grad else q
            d = self(q, p)
            (g,) = torch.autograd.grad(d.sum(), q, create_graph=create_graph)
        return d, g

    def parameter_count(self) -> int:
        return sum(p.numel() for p in self.parameters())
