"""First-order estimate of the point term near the robot, blended with the network (docs/query.md,
"First-order blend").

For a moving sphere s with gap ``h_s(q) = |p - c_s(q)| - r_s``, linearising ``h_s`` about q gives the
joint-space distance to its zero set ``e_s = h_s / |grad h_s|`` (``grad h_s = -J_s^T n``, n the unit vector
c_s -> p). ``e = min_s e_s`` estimates ``d_c`` (outside every sphere: the nearest contact; inside: the
escape from the deepest hold, negative). It is exact to first order at the boundary, where the network is
weakest (measured on held-out Panda points that decide: MAE 0.0005 vs 0.076 rad within 0.02 rad of
the boundary), and wrong far from it, where the network is good. The field uses
``w e + (1 - w) d_hat`` with ``w = 1`` for ``|e| <= full``, 0 for ``|e| >= none`` and a smoothstep in
between (tighter limits for points inside a sphere); the certified bounds are applied after it, so
signs stay the sphere model's.

Both engines' forms live here: ``Blend`` / ``estimate`` / ``blended_and_gradient`` (torch: the gradient
by autograd) and the numba functions below them (the compiled kernel: the closed-form gradient). With
``h_s = |p - c_s| - r_s`` and ``grad h_s = -J_s^T n``, the gradient of ``e`` needs the Hessian of ``h_s``:
``H[k, m] = (J_k . J_m - (n . J_k)(n . J_m)) / |p - c_s| - n . dJ_k/dq_m``, where for two joints that both
move the sphere ``dJ_k/dq_m = a_u x J_d`` (u the upstream joint of the two, d the other; 0 if u is
prismatic). Then ``grad e = grad h / |grad h| - h H grad h / |grad h|^3``. Tests feed both the same inputs
(tests/field/rules/test_first_order.py) and compare with finite differences.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import torch
from numba import njit

from ..._config import meta_section
from ...errors import InvalidInputError
from ...robots._fk_kernels import axis_world

# Deep in a sphere the estimate means nothing (at the centre n is undefined and |grad h| arbitrary): it is
# faded out between a quarter and half of the sphere's radius deep, whatever |e| says.
DEPTH_FULL, DEPTH_NONE = 0.25, 0.5


class BlendParams(NamedTuple):
    """``Blend`` as the compiled kernel reads it (float32 scalars: the kernel's arithmetic is float32)."""

    full: np.float32
    none: np.float32
    inside_full: np.float32
    inside_none: np.float32


@dataclass(frozen=True)
class Blend:
    """``full``: |e| (rad) below which the estimate alone is used; ``none``: above which the network
    alone, for points outside every sphere (``e > 0``); ``inside_full`` / ``inside_none`` the same for
    points a sphere holds (``e < 0``), where the estimate degrades sooner (deep in a sphere ``n`` turns fast
    and the estimate's gradient grows far beyond 1). All 0 (the default): off. A model's JSON holds the
    values chosen for it on validation data (``build/ship.py``: ``choose_estimates``)."""

    full: float = 0.0
    none: float = 0.0
    inside_full: float = 0.0
    inside_none: float = 0.0

    def __post_init__(self) -> None:
        for lo, hi in ((self.full, self.none), (self.inside_full, self.inside_none)):
            if not (0.0 <= lo <= hi) or (hi > 0 and lo == hi) or (self.none > 0) != (hi > 0):
                raise InvalidInputError(
                    f"first-order blend needs 0 <= full < none on both sides (or all 0), got {self}"
                )

    @classmethod
    def from_meta(cls, meta: dict) -> "Blend":
        fields = ("full", "none", "inside_full", "inside_none")
        doc = meta_section(meta, "first_order", {k: (int, float) for k in fields}, f"{', '.join(fields)} to numbers")
        return cls(**doc) if doc else cls()

    def to_dict(self) -> dict:
        return {"full": self.full, "none": self.none, "inside_full": self.inside_full, "inside_none": self.inside_none}

    def params(self) -> BlendParams:
        return BlendParams(*(np.float32(v) for v in (self.full, self.none, self.inside_full, self.inside_none)))

    @property
    def on(self) -> bool:
        return self.none > 0

    def weight(self, e: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
        """``w = w_e(e) * w_depth(x)``: smoothstep from 1 at ``|e| = full`` to 0 at ``none`` (the inside pair
        for ``e < 0``), times one from 1 at ``x = DEPTH_FULL`` to 0 at ``DEPTH_NONE``, x the depth of the
        estimate's sphere over its radius (<= 0 outside it; differentiable, so autograd gives ``grad w``)."""
        full = torch.where(e >= 0, self.full, self.inside_full).to(e)
        span = torch.where(e >= 0, self.none - self.full, self.inside_none - self.inside_full).to(e)
        return _smooth_off((e.abs() - full) / span) * _smooth_off((x - DEPTH_FULL) / (DEPTH_NONE - DEPTH_FULL))

    def mix(self, raw: torch.Tensor, e: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
        if not self.on:
            return raw
        w = self.weight(e, x)
        return w * e + (1.0 - w) * raw


def _smooth_off(t: torch.Tensor) -> torch.Tensor:
    """1 for t <= 0, 0 for t >= 1, smoothstep between (C1)."""
    t = t.clamp(0.0, 1.0)
    return 1.0 - t * t * (3.0 - 2.0 * t)


def estimate(
    J: torch.Tensor, centres: torch.Tensor, radius: torch.Tensor, points: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """``e = min_s h_s / |J_s^T n_s|`` per pair and ``x = depth / r`` of its sphere: ``J (M, S, dim, dof)``
    and ``centres (M, S, dim)`` of the moving spheres at each pair's configuration, ``radius (S,)``,
    ``points (M, dim)`` -> ``(M,), (M,)``."""
    diff = points[:, None, :] - centres
    dist = torch.linalg.vector_norm(diff, dim=-1)
    n = diff / dist[..., None].clamp_min(1e-12)
    grad_h = torch.einsum("msa,msaj->msj", n, J)  # -grad h (the sign does not change the norm)
    e, s = ((dist - radius) / torch.linalg.vector_norm(grad_h, dim=-1).clamp_min(1e-9)).min(-1)
    rows = torch.arange(len(e), device=e.device)
    return e, (radius[s] - dist[rows, s]) / radius[s]


def blended_and_gradient(
    robot, q: torch.Tensor, points: torch.Tensor, raw: torch.Tensor, moving: torch.Tensor, blend: Blend
):
    """``v = w e + (1 - w) raw`` and ``dv/dq`` minus the ``(1 - w) grad raw`` term (the caller has the
    network's gradient), plus ``w``, for one point per configuration: one backward pass through the
    differentiable kinematics, float64 (the compiled kernel has the closed form)."""
    with torch.enable_grad():
        qd = q.detach().double().requires_grad_(True)
        dim = robot.workspace_dim
        centres = robot.spheres_3d(qd)[:, moving, :dim]  # differentiable: qd requires grad
        J = robot.sphere_jacobian(qd)[:, moving]
        e, x = estimate(J, centres, robot.sphere_radius.double()[moving], points.double())
        w = blend.weight(e, x)
        v = w * e + (1.0 - w) * raw.detach().double()  # raw held constant: its gradient is added outside
        (g,) = torch.autograd.grad(v.sum(), qd)
    return v.detach(), g, w.detach()


# ------------------------------------------------------------------ the compiled twins (numba)
@njit(cache=True)
def estimate_nb(p, cm, Jm, radius):  # pragma: no cover
    """``(e, s)``: the smallest ``h_s / |J_s^T n_s|`` over the moving spheres and its sphere."""
    dim, J = p.shape[0], Jm.shape[1]
    best, arg = np.float32(np.inf), 0
    for s in range(cm.shape[0]):
        d2 = np.float32(0.0)
        for a in range(dim):
            d2 += (p[a] - cm[s, a]) ** 2
        dist = np.sqrt(d2)
        inv = np.float32(1.0) / max(dist, np.float32(1e-12))
        gn2 = np.float32(0.0)
        for j in range(J):
            acc = np.float32(0.0)
            for a in range(dim):
                acc += (p[a] - cm[s, a]) * inv * Jm[s, j, a]
            gn2 += acc * acc
        e = (dist - radius[s]) / max(np.sqrt(gn2), np.float32(1e-9))
        if e < best:
            best, arg = e, s
    return best, arg


@njit(cache=True, inline="always")
def unit_towards(p, cm, s, n):  # pragma: no cover
    """``n`` := the unit vector from sphere s's centre to p (first ``dim`` entries); returns the distance."""
    d2 = np.float32(0.0)
    for a in range(p.shape[0]):
        n[a] = p[a] - cm[s, a]
        d2 += n[a] * n[a]
    dist = max(np.sqrt(d2), np.float32(1e-12))
    for a in range(p.shape[0]):
        n[a] /= dist
    return dist


@njit(cache=True)
def estimate_gradient_nb(p, cm, Jm, s, radius, moving, kin, R, g_out):  # pragma: no cover
    """``de/dq`` for the estimate's sphere s (module doc) into ``g_out (dof,)``; ``moving`` the moving
    spheres' indices, ``kin`` the ``KinematicArrays``."""
    sphere, moves, anc, axis, revolute = moving, kin.moves, kin.ancestors, kin.axis, kin.revolute
    dim, J = p.shape[0], Jm.shape[1]
    n = np.zeros(3, dtype=np.float32)
    dist = unit_towards(p, cm, s, n)
    nJ = np.zeros(J, dtype=np.float32)  # n . J_k = -grad h_k
    for k in range(J):
        for a in range(dim):
            nJ[k] += n[a] * Jm[s, k, a]
    gn2 = np.float32(0.0)
    for k in range(J):
        gn2 += nJ[k] * nJ[k]
    gn = max(np.sqrt(gn2), np.float32(1e-9))
    h = dist - radius[s]
    aw = np.zeros(3, dtype=np.float32)
    for k in range(J):
        Hg = np.float32(0.0)  # (H grad h)_k
        for m in range(J):
            if not (moves[sphere[s], k] and moves[sphere[s], m]):
                continue
            JJ = np.float32(0.0)
            for a in range(dim):
                JJ += Jm[s, k, a] * Jm[s, m, a]
            hkm = (JJ - nJ[k] * nJ[m]) / dist
            u, d = (k, m) if (k == m or anc[m, k]) else (m, k)
            if revolute[u]:
                axis_world(R, axis, u, aw)
                c0 = aw[1] * Jm[s, d, 2] - aw[2] * Jm[s, d, 1]
                c1 = aw[2] * Jm[s, d, 0] - aw[0] * Jm[s, d, 2]
                c2 = aw[0] * Jm[s, d, 1] - aw[1] * Jm[s, d, 0]
                cr = (c0, c1, c2)
                for a in range(dim):
                    hkm -= n[a] * cr[a]
            Hg += hkm * (-nJ[m])
        g_out[k] = -nJ[k] / gn - h * Hg / (gn * gn * gn)


@njit(cache=True, inline="always")
def smooth_off_nb(t):  # pragma: no cover
    """``(value, d value / dt)`` of 1 - smoothstep(t) on [0, 1]."""
    if t <= 0:
        return np.float32(1.0), np.float32(0.0)
    if t >= 1:
        return np.float32(0.0), np.float32(0.0)
    return np.float32(1.0) - t * t * (np.float32(3.0) - np.float32(2.0) * t), np.float32(-6.0) * t * (
        np.float32(1.0) - t
    )


@njit(cache=True, inline="always")
def weight_nb(e, x, blend):  # pragma: no cover
    """``(w, dw/de, dw/dx)`` of ``Blend.weight``; ``blend`` a ``BlendParams``."""
    full, none = (blend.full, blend.none) if e >= 0 else (blend.inside_full, blend.inside_none)
    if none <= 0:
        return np.float32(0.0), np.float32(0.0), np.float32(0.0)
    span = none - full
    we, dwe = smooth_off_nb((abs(e) - full) / span)
    dspan = np.float32(DEPTH_NONE - DEPTH_FULL)
    wd, dwd = smooth_off_nb((x - np.float32(DEPTH_FULL)) / dspan)
    sign = np.float32(1.0) if e > 0 else np.float32(-1.0)
    return we * wd, dwe / span * sign * wd, we * dwd / dspan


@njit(cache=True, inline="always")
def depth_ratio(p, cm, s, radius):  # pragma: no cover
    """``x = (r_s - |p - c_s|) / r_s``: how deep sphere s holds p, over its radius (<= 0 outside)."""
    d2 = np.float32(0.0)
    for a in range(p.shape[0]):
        d2 += (p[a] - cm[s, a]) ** 2
    return (radius[s] - np.sqrt(d2)) / radius[s]


@njit(cache=True)
def depth_gradient(p, cm, Jm, s, radius, g_out):  # pragma: no cover
    """``dx/dq = (n . J_k) / r_s`` (x = -h_s / r_s, grad h_s = -J_s^T n)."""
    n = np.zeros(3, dtype=np.float32)
    unit_towards(p, cm, s, n)
    for k in range(Jm.shape[1]):
        acc = np.float32(0.0)
        for a in range(p.shape[0]):
            acc += n[a] * Jm[s, k, a]
        g_out[k] = acc / radius[s]


@njit(cache=True, inline="always")
def mix_nb(p, raw, cm, Jm, radius, blend):  # pragma: no cover
    """``Blend.mix`` for one pair: the network's value blended with the estimate (``cm (S_m, 3)`` and
    ``Jm`` of the moving spheres)."""
    if blend.none <= 0:
        return raw
    e, s = estimate_nb(p, cm[:, : p.shape[0]], Jm, radius)
    w = weight_nb(e, depth_ratio(p, cm, s, radius), blend)[0]
    return w * e + (1 - w) * raw
