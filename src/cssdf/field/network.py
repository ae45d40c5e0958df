"""Inference-only form of a trained CSSDF-Net, built for the query engine.

- Batch norm (eval statistics) is folded into the preceding linear layer; dropout is the identity.
- The first layer is split into its q and p parts (the encoding acts per coordinate): the q part is
  evaluated once per configuration and broadcast over the point set, the p part once per point.
- The input gradient of a few selected (q, p) pairs is computed by an explicit backward pass through
  the stored pre-activations (no general autograd graph).
Numbers agree with ``CSSDFNet.eval()`` to float32 round-off (tested).

Below ``FastNet``, its compiled twin for the CPU kernel: The network half of the compiled CPU query
(numba): CSSDF-Net's trunk on a few rows and one row's input gradient, with a fixed summation order
(a row's value never depends on the rows evaluated with it). Same numbers as FastNet to float32 round-off (tested).
``FastNet.arrays()`` packs the weights for it (``NetArrays``).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import torch
from numba import njit

from .._arrays import contiguous_f32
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


class NetArrays(NamedTuple):
    """``FastNet`` as the compiled kernel reads it: the q part (``centre_q``, ``half_q``, ``Wq_t (Eq, W)``)
    and the virtual point's first-layer features ``fv (W,)``; the p part (``centre_p``, ``half_p``,
    ``Wp_t (Ep, W)``, ``b0``), ``freqs``; the trunk ``Ws (L, W, W)`` (out, in), ``Wts`` (in, out), ``bs (L,
    W)``, the head ``w_head (W,)``, ``b_head``; the activation's code and whether blocks are residual."""

    centre_q: np.ndarray
    half_q: np.ndarray
    Wq_t: np.ndarray
    fv: np.ndarray
    centre_p: np.ndarray
    half_p: np.ndarray
    freqs: np.ndarray
    Wp_t: np.ndarray
    b0: np.ndarray
    Ws: np.ndarray
    Wts: np.ndarray
    bs: np.ndarray
    w_head: np.ndarray
    b_head: np.float32
    code: int
    residual: bool


class NetBuffers(NamedTuple):
    """Scratch of ``evaluate_rows``: the kept chunk's pre-activations ``Z0k (m, W)``, ``Zkk (L, m, W)``
    (the gradient reads them), the other chunks' ``Z0s``, ``Zks``, the hidden state ``H`` and a point's
    encoding ``enc_p``."""

    Z0k: np.ndarray
    Zkk: np.ndarray
    Z0s: np.ndarray
    Zks: np.ndarray
    H: np.ndarray
    enc_p: np.ndarray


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

    def arrays(self, virtual_point: torch.Tensor) -> NetArrays:
        """The compiled kernel's pack; ``virtual_point (dim,)`` gives ``fv``."""
        dof = self.dof
        fv = contiguous_f32(self.p_features(virtual_point[None].to(self.b0))[0])
        return NetArrays(
            contiguous_f32(self.centre[:dof]),
            contiguous_f32(self.half[:dof]),
            contiguous_f32(self.Wq_t),
            fv,
            contiguous_f32(self.centre[dof:]),
            contiguous_f32(self.half[dof:]),
            contiguous_f32(self.freqs),
            contiguous_f32(self.Wp_t),
            contiguous_f32(self.b0),
            np.stack([contiguous_f32(W) for W in self.back]),
            np.stack([contiguous_f32(Wt) for Wt, _ in self.blocks]),
            np.stack([contiguous_f32(b) for _, b in self.blocks]),
            contiguous_f32(self.w_head),
            np.float32(self.b_head),
            ACTIVATION_CODES[self.act],
            bool(self.residual),
        )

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
        return torch.addmm(self.b0, self._encode(pn).reshape(-1, self.Wp_t.shape[0]), self.Wp_t).reshape(
            *p.shape[:-1], -1
        )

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
            de = torch.cat(
                [torch.ones_like(qn[..., None]), torch.cos(ang) * self.freqs, -torch.sin(ang) * self.freqs], -1
            )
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


# ------------------------------------------------------------------ the compiled twin (numba)
RELU, SILU, SOFTPLUS = 0, 1, 2
ACTIVATION_CODES = {"relu": RELU, "silu": SILU, "softplus": SOFTPLUS}
CHUNK = 32  # rows per network pass (a multiple of 4: _affine works in fours)


@njit(cache=True, inline="always")
def act(code, z):  # pragma: no cover
    """ReLU or softplus (SiLU has its vectorised row form, _silu_rows)."""
    if code == RELU:
        return z if z > 0 else np.float32(0.0)
    t = np.float32(10.0) * z  # softplus, beta 10 (torch: linear above beta z = 20)
    return z if t > 20 else np.log1p(np.exp(t)) / np.float32(10.0)


@njit(cache=True, inline="always")
def slope(code, z):  # pragma: no cover
    if code == RELU:
        return np.float32(1.0) if z > 0 else np.float32(0.0)
    if code == SILU:
        s = np.float32(1.0) / (np.float32(1.0) + np.exp(-z))
        return s * (np.float32(1.0) + z * (np.float32(1.0) - s))
    return np.float32(1.0) / (np.float32(1.0) + np.exp(np.float32(-10.0) * z))


@njit(cache=True, fastmath=True)
def affine(H, W, b, Z, m):  # pragma: no cover
    """``Z[:m] = H[:m] @ W.T + b`` with ``W (out, in)``: 4 x 4 blocks of dot products, whose 16
    reductions over the inputs vectorise. Rows are done in fours (the buffers have room: CHUNK is a
    multiple of 4), so every row gets the same instructions whatever ``m`` and its position: a row's
    value never depends on the rows evaluated with it."""
    O, K = W.shape
    O4 = O - O % 4
    for r0 in range(0, m, 4):
        for j0 in range(0, O4, 4):
            s00 = s01 = s02 = s03 = s10 = s11 = s12 = s13 = np.float32(0.0)
            s20 = s21 = s22 = s23 = s30 = s31 = s32 = s33 = np.float32(0.0)
            for k in range(K):
                h0, h1, h2, h3 = H[r0, k], H[r0 + 1, k], H[r0 + 2, k], H[r0 + 3, k]
                w0, w1, w2, w3 = W[j0, k], W[j0 + 1, k], W[j0 + 2, k], W[j0 + 3, k]
                s00 += h0 * w0
                s01 += h0 * w1
                s02 += h0 * w2
                s03 += h0 * w3
                s10 += h1 * w0
                s11 += h1 * w1
                s12 += h1 * w2
                s13 += h1 * w3
                s20 += h2 * w0
                s21 += h2 * w1
                s22 += h2 * w2
                s23 += h2 * w3
                s30 += h3 * w0
                s31 += h3 * w1
                s32 += h3 * w2
                s33 += h3 * w3
            Z[r0, j0], Z[r0, j0 + 1], Z[r0, j0 + 2], Z[r0, j0 + 3] = (
                s00 + b[j0],
                s01 + b[j0 + 1],
                s02 + b[j0 + 2],
                s03 + b[j0 + 3],
            )
            Z[r0 + 1, j0], Z[r0 + 1, j0 + 1], Z[r0 + 1, j0 + 2], Z[r0 + 1, j0 + 3] = (
                s10 + b[j0],
                s11 + b[j0 + 1],
                s12 + b[j0 + 2],
                s13 + b[j0 + 3],
            )
            Z[r0 + 2, j0], Z[r0 + 2, j0 + 1], Z[r0 + 2, j0 + 2], Z[r0 + 2, j0 + 3] = (
                s20 + b[j0],
                s21 + b[j0 + 1],
                s22 + b[j0 + 2],
                s23 + b[j0 + 3],
            )
            Z[r0 + 3, j0], Z[r0 + 3, j0 + 1], Z[r0 + 3, j0 + 2], Z[r0 + 3, j0 + 3] = (
                s30 + b[j0],
                s31 + b[j0 + 1],
                s32 + b[j0 + 2],
                s33 + b[j0 + 3],
            )
        for r in range(r0, r0 + 4):
            for j in range(O4, O):  # widths that are not a multiple of 4
                acc = np.float32(0.0)
                for k in range(K):
                    acc += H[r, k] * W[j, k]
                Z[r, j] = acc + b[j]


@njit(cache=True, inline="always")
def encode(x, centre_, half, freqs, out):  # pragma: no cover
    """Per-coordinate encoding ``[x, sin(f x), cos(f x)]`` of the normalised ``x`` (FastNet._encode)."""
    F = freqs.shape[0]
    per = 1 + 2 * F
    for c in range(x.shape[0]):
        xn = (x[c] - centre_[c]) / half[c]
        out[c * per] = xn
        for k in range(F):
            out[c * per + 1 + k] = np.sin(xn * freqs[k])
            out[c * per + 1 + F + k] = np.cos(xn * freqs[k])


@njit(cache=True, fastmath=True)
def _silu_rows(Z, m, A, bits):  # pragma: no cover
    """``A[:m] = silu(Z[:m])`` with an exp the compiler can vectorise (libm's expf is a scalar call,
    a third of the network's time): ``exp(-z) = 2^n 2^f``, ``n = round(-z log2 e)``, ``2^f`` by its
    degree-7 Taylor polynomial on ``|f| <= 1/2`` (relative error < 5e-9, below float32's 6e-8), and
    ``2^n`` built in the exponent bits. ``bits (W,)`` int32 scratch."""
    scale = bits.view(np.float32)
    for r in range(m):
        for j in range(Z.shape[1]):
            t = min(max(-Z[r, j] * np.float32(1.4426950408889634), np.float32(-126.0)), np.float32(126.0))
            n = np.floor(t + np.float32(0.5))
            f = (t - n) * np.float32(0.6931471805599453)  # 2^(t - n) = e^f
            p = np.float32(1.0 / 5040.0)
            p = p * f + np.float32(1.0 / 720.0)
            p = p * f + np.float32(1.0 / 120.0)
            p = p * f + np.float32(1.0 / 24.0)
            p = p * f + np.float32(1.0 / 6.0)
            p = p * f + np.float32(0.5)
            p = p * f + np.float32(1.0)
            p = p * f + np.float32(1.0)
            A[r, j] = p
            bits[j] = (np.int32(n) + np.int32(127)) << np.int32(23)
        for j in range(Z.shape[1]):
            A[r, j] = Z[r, j] / (np.float32(1.0) + A[r, j] * scale[j])


@njit(cache=True)
def _activate(code, Z, m, A, bits):  # pragma: no cover
    if code == SILU:
        _silu_rows(Z, m, A, bits)
        return
    for r in range(m):
        for j in range(Z.shape[1]):
            A[r, j] = act(code, Z[r, j])


@njit(cache=True)
def network(Z0, m, Ws, bs, w_head, b_head, code, residual, H, Zk, out):  # pragma: no cover
    """The trunk on the first ``m`` rows of ``Z0`` (first-layer pre-activations) -> ``out[:m]``; every
    layer's pre-activations land in ``Zk (depth, CHUNK, W)`` (the backward pass reads them)."""
    W = Z0.shape[1]
    A, bits = np.empty((m, W), np.float32), np.empty(W, np.int32)
    _activate(code, Z0, m, H, bits)
    for r in range(m, min(H.shape[0], m + 3 - (m + 3) % 4)):
        H[r] = 0.0  # _affine also reads these (padding to four rows): keep them finite
    for l in range(Ws.shape[0]):
        Z = Zk[l]
        affine(H, Ws[l], bs[l], Z, m)
        _activate(code, Z, m, A, bits)
        for r in range(m):
            for j in range(W):
                H[r, j] = H[r, j] + A[r, j] if residual else A[r, j]
    for r in range(m):
        s = b_head
        for j in range(W):
            s += H[r, j] * w_head[j]
        out[r] = s


@njit(cache=True, fastmath=True)
def row_gradient(Z0, Zk, r, qn, net, g_out):  # pragma: no cover
    """``d d_hat / dq`` of row ``r`` of a ``network`` pass (pre-activations ``Z0`` and ``Zk``; ``qn`` the
    normalised q): an explicit backward pass (``FastNet.backward``)."""
    freqs, half_q, Wq_t, Wts, w_head, code, residual = (
        net.freqs,
        net.half_q,
        net.Wq_t,
        net.Wts,
        net.w_head,
        net.code,
        net.residual,
    )
    L, W = Wts.shape[0], Z0.shape[1]
    g = w_head.copy()
    gs = np.empty(W, dtype=np.float32)
    for l in range(L - 1, -1, -1):
        for j in range(W):
            gs[j] = g[j] * slope(code, Zk[l, r, j])
        for k in range(W):  # (gs @ W_l)[k] = sum_j gs[j] W_l[j, k], a contiguous dot with W_l^T's row k
            acc = np.float32(0.0)
            for j in range(W):
                acc += gs[j] * Wts[l, k, j]
            g[k] = g[k] + acc if residual else acc
    for j in range(W):
        g[j] *= slope(code, Z0[r, j])
    F = freqs.shape[0]
    per = 1 + 2 * F
    for c in range(qn.shape[0]):
        acc = np.float32(0.0)
        for e in range(per):
            de = np.float32(1.0)
            if e >= 1 and e <= F:
                de = np.cos(qn[c] * freqs[e - 1]) * freqs[e - 1]
            elif e > F:
                de = -np.sin(qn[c] * freqs[e - 1 - F]) * freqs[e - 1 - F]
            ge = np.float32(0.0)
            row = c * per + e
            for j in range(W):
                ge += g[j] * Wq_t[row, j]
            acc += ge * de
        g_out[c] = acc / half_q[c]


@njit(cache=True, inline="always")
def first_layer(fq, p, centre_p, half_p, freqs, Wp_t, b0, enc, z):  # pragma: no cover
    """``z = fq + [encoded p] @ Wp_t + b0`` for one point."""
    encode(p, centre_p, half_p, freqs, enc)
    for j in range(z.shape[0]):
        z[j] = fq[j] + b0[j]
    for e in range(enc.shape[0]):
        a = enc[e]
        for j in range(z.shape[0]):
            z[j] += a * Wp_t[e, j]


@njit(cache=True)
def evaluate_rows(rows, n, pts, fq, net, bufs, keep, out, rawv):  # pragma: no cover
    """The network at the points ``rows[:n]`` (-1: the virtual point), CHUNK rows at a time; the
    points' outputs go to ``rawv``. With ``keep`` the first chunk's pre-activations stay in the keep
    buffers (for the gradient). Returns the virtual row's output (nan if none)."""
    centre_p, half_p, freqs, Wp_t, b0, fv = net.centre_p, net.half_p, net.freqs, net.Wp_t, net.b0, net.fv
    Ws, bs, w_head, b_head, code, residual = net.Ws, net.bs, net.w_head, net.b_head, net.code, net.residual
    Z0k, Zkk, Z0s, Zks, H, enc_p = bufs.Z0k, bufs.Zkk, bufs.Z0s, bufs.Zks, bufs.H, bufs.enc_p
    d_virtual = np.float32(np.nan)
    for s in range(0, n, CHUNK):
        m = min(CHUNK, n - s)
        Z0, Zk = (Z0k, Zkk) if keep and s == 0 else (Z0s, Zks)
        for r in range(m):
            i = rows[s + r]
            if i < 0:
                for j in range(fq.shape[0]):
                    Z0[r, j] = fq[j] + fv[j]
            else:
                first_layer(fq, pts[i], centre_p, half_p, freqs, Wp_t, b0, enc_p, Z0[r])
        network(Z0, m, Ws, bs, w_head, b_head, code, residual, H, Zk, out)
        for r in range(m):
            i = rows[s + r]
            if i < 0:
                d_virtual = out[r]
            else:
                rawv[i] = out[r]
    return d_virtual
