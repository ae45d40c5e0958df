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


def _slope(name: str, z: torch.Tensor) -> torch.Tensor:
    """The activation's derivative at the pre-activations ``z``."""
    if name == "relu":
        return (z > 0).to(z.dtype)
    if name == "silu":
        s = torch.sigmoid(z)
        return torch.addcmul(s, z * s, 1.0 - s)  # s (1 + z (1 - s))
    if name == "softplus":
        return torch.sigmoid(10.0 * z)
    raise ValueError(name)


def _act(name: str, z: torch.Tensor, inplace: bool = True) -> torch.Tensor:
    if name == "relu":
        return torch.relu_(z) if inplace else torch.relu(z)
    if name == "silu":
        return torch.nn.functional.silu(z, inplace=inplace)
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
        # the backward multiplies by W itself: contiguous copies are ~30 % faster than a transposed view
        self.back = [Wt.T.contiguous() for Wt, _ in self.blocks]
        self.Wq = self.Wq_t.T.contiguous()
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
        self.back = [t.to(device=device, dtype=dtype) for t in self.back]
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
    def trunk(self, z0: torch.Tensor, keep: bool = False) -> torch.Tensor | tuple[torch.Tensor, torch.Tensor]:
        """``z0 (M, W)`` pre-activations of the first layer -> ``d (M,)``; works in place on z0 unless
        ``keep``, which also returns every layer's pre-activations ``(depth + 1, M, W)`` for ``backward``."""
        if not keep:
            h = _act(self.act, z0)
            for Wt, b in self.blocks:
                a = _act(self.act, torch.addmm(b, h, Wt))
                h = h.add_(a) if self.residual else a
            return h @ self.w_head + self.b_head
        Z = z0.new_empty(len(self.blocks) + 1, *z0.shape)  # one tensor: the backward slices it in one op
        Z[0] = z0
        h = _act(self.act, z0, inplace=False)
        for k, (Wt, b) in enumerate(self.blocks, 1):
            a = _act(self.act, torch.addmm(b, h, Wt, out=Z[k]), inplace=False)
            h = h.add_(a) if self.residual else a
        return h @ self.w_head + self.b_head, Z

    def backward(self, Z: torch.Tensor, rows: torch.Tensor, q: torch.Tensor) -> torch.Tensor:
        """``dd/dq (K, dof)`` of the rows ``rows (K,)`` of a ``trunk(..., keep=True)`` pass (its
        pre-activations ``Z``), whose configurations are ``q (K, dof)``: an explicit backward pass."""
        S = _slope(self.act, Z[:, rows])  # (depth + 1, K, W), all layers at once: few, larger ops
        g = self.w_head.expand(rows.numel(), -1)
        for k in range(len(self.back), 0, -1):
            gs = g * S[k]
            g = torch.addmm(g, gs, self.back[k - 1]) if self.residual else gs @ self.back[k - 1]
        g = (g * S[0]) @ self.Wq  # (K, Eq): d/d(encoded q)
        qn = (q - self.centre[: self.dof]) / self.half[: self.dof]
        if self.F:
            ang = qn[..., None] * self.freqs
            de = torch.cat([torch.ones_like(qn[..., None]), torch.cos(ang) * self.freqs, -torch.sin(ang) * self.freqs], -1)
            g = (g.reshape(*qn.shape, -1) * de).sum(-1)
        return g / self.half[: self.dof]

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
        d, zs = self.trunk(self.q_features(q) + self.p_features(p), keep=True)
        return d, self.backward(zs, torch.arange(len(q), device=q.device), q)
