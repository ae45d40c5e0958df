"""Inference-only form of a trained CSSDF-Net, built for the query engine.

- Batch norm (eval statistics) is folded into the preceding linear layer; dropout is the identity.
- The first layer is split into its q and p parts (the encoding acts per coordinate): the q part is
  evaluated once per configuration and broadcast over the point set, the p part once per point.
- The input gradient of a few selected (q, p) pairs is computed by an explicit backward pass through
  the stored pre-activations (no general autograd graph).
Numbers agree with ``CSSDFNet.eval()`` to float32 round-off (tested).
"""

from __future__ import annotations

import math

import torch

from ..net.model import CSSDFNet


def _act_and_slope(name: str, z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    if name == "relu":
        return torch.relu(z), (z > 0).to(z.dtype)
    if name == "silu":
        s = torch.sigmoid(z)
        return z * s, s * (1 + z * (1 - s))
    if name == "softplus":
        return torch.nn.functional.softplus(z, beta=10.0), torch.sigmoid(10.0 * z)
    raise ValueError(name)


def _act(name: str, z: torch.Tensor) -> torch.Tensor:
    if name == "relu":
        return torch.relu_(z)
    if name == "silu":
        return torch.nn.functional.silu(z, inplace=True)
    return torch.nn.functional.softplus(z, beta=10.0)


def _folded(block) -> tuple[torch.Tensor, torch.Tensor]:
    W, b = block.linear.weight.detach(), block.linear.bias.detach()
    norm = block.norm
    if isinstance(norm, torch.nn.BatchNorm1d):
        s = norm.weight.detach() / torch.sqrt(norm.running_var + norm.eps)
        W, b = W * s[:, None], (b - norm.running_mean) * s + norm.bias.detach()
    return W.clone(), b.clone()


class FastNet:
    def __init__(self, model: CSSDFNet) -> None:
        cfg = model.cfg
        self.cfg, self.dof, self.act = cfg, cfg.dof, cfg.activation
        self.F = cfg.frequencies
        per = 1 + 2 * self.F
        W0, b0 = _folded(model.stem)
        self.Wq_t = W0[:, : cfg.dof * per].T.contiguous()  # (Eq, W)
        self.Wp_t = W0[:, cfg.dof * per :].T.contiguous()  # (Ep, W)
        self.b0 = b0
        self.blocks = [(W.T.contiguous(), b) for W, b in map(_folded, model.blocks)]  # (W^T, bias) per block
        self.residual = cfg.residual
        self.w_head = model.head.weight.detach()[0].clone()
        self.b_head = float(model.head.bias.detach()[0])
        self.centre, self.half = model.x_centre.detach().clone(), model.x_half_range.detach().clone()
        self.freqs = math.pi * 2.0 ** torch.arange(self.F, dtype=torch.float32)

    def to(self, device=None, dtype=None) -> "FastNet":
        for k, v in list(vars(self).items()):
            if isinstance(v, torch.Tensor):
                setattr(self, k, v.to(device=device, dtype=dtype))
        self.blocks = [tuple(t.to(device=device, dtype=dtype) for t in blk) for blk in self.blocks]
        return self

    # ------------------------------------------------------------------ encoding
    def _encode(self, xn: torch.Tensor) -> torch.Tensor:
        if self.F == 0:
            return xn
        ang = xn[..., None] * self.freqs
        return torch.cat([xn[..., None], torch.sin(ang), torch.cos(ang)], -1).flatten(-2)

    def q_features(self, q: torch.Tensor) -> torch.Tensor:
        """``(B, W)``: the q part of the first layer (no bias)."""
        qn = (q - self.centre[: self.dof]) / self.half[: self.dof]
        return self._encode(qn) @ self.Wq_t

    def p_features(self, p: torch.Tensor) -> torch.Tensor:
        """``(..., W)``: the p part of the first layer plus its bias."""
        pn = (p - self.centre[self.dof :]) / self.half[self.dof :]
        return torch.addmm(self.b0, self._encode(pn).reshape(-1, self.Wp_t.shape[0]), self.Wp_t).reshape(*p.shape[:-1], -1)

    # ------------------------------------------------------------------- forward
    def trunk(self, z0: torch.Tensor) -> torch.Tensor:
        """``z0 (M, W)`` pre-activations of the first layer -> ``d (M,)``; works in place on z0."""
        h = _act(self.act, z0)
        for Wt, b in self.blocks:
            z = torch.addmm(b, h, Wt)
            h = h.add_(_act(self.act, z)) if self.residual else _act(self.act, z)
        return h @ self.w_head + self.b_head

    def distance(self, fq: torch.Tensor, fp: torch.Tensor, chunk: int = 8192) -> torch.Tensor:
        """``fq (B, W)`` x ``fp (B or 1, N, W)`` -> ``(B, N)``, chunked over points."""
        B, N = fq.shape[0], fp.shape[1]
        out = fq.new_empty(B, N)
        step = max(1, chunk // max(B, 1))
        for i in range(0, N, step):
            z0 = (fq[:, None, :] + fp[:, i : i + step]).reshape(-1, fq.shape[1])
            out[:, i : i + step] = self.trunk(z0).reshape(B, -1)
        return out

    def distance_and_gradient(self, q: torch.Tensor, p: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """One point per configuration: ``q (M, dof)``, ``p (M, dim)`` -> ``d (M,)``, ``dd/dq (M, dof)``."""
        qn = (q - self.centre[: self.dof]) / self.half[: self.dof]
        z = self._encode(qn) @ self.Wq_t + self.p_features(p)
        h, s = _act_and_slope(self.act, z)
        slopes = [s]
        for Wt, b in self.blocks:
            a, s = _act_and_slope(self.act, torch.addmm(b, h, Wt))
            slopes.append(s)
            h = h + a if self.residual else a
        d = h @ self.w_head + self.b_head
        g = self.w_head.expand_as(h)
        for (Wt, _), s in zip(reversed(self.blocks), reversed(slopes[1:])):
            back = (g * s) @ Wt.T
            g = g + back if self.residual else back
        g = (g * slopes[0]) @ self.Wq_t.T  # (M, Eq): d/d(encoded q)
        if self.F:
            ang = qn[..., None] * self.freqs
            de = torch.cat([torch.ones_like(qn[..., None]), torch.cos(ang) * self.freqs, -torch.sin(ang) * self.freqs], -1)
            g = (g.reshape(*qn.shape, -1) * de).sum(-1)
        return d, g / self.half[: self.dof]
