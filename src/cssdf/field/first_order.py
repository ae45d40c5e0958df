"""First-order estimate of the point term near the robot, blended with the network (docs/query.md,
"First-order blend").

For a moving sphere s with gap ``h_s(q) = |p - c_s(q)| - r_s``, linearising ``h_s`` about q gives the
joint-space distance to its zero set ``e_s = h_s / |grad h_s|`` (``grad h_s = -J_s^T n``, n the unit vector
c_s -> p). ``e = min_s e_s`` estimates ``d_c`` (outside every sphere: the nearest contact; inside: the
escape from the deepest hold, negative). It is exact to first order at the boundary, where the network is
weakest (measured on held-out Panda points that decide: MAE 0.0005 vs 0.076 rad within 0.02 rad of
the boundary), and wrong far from it, where the network is good. The field uses
``w e + (1 - w) d_hat`` with ``w = 1`` for ``|e| <= full``, 0 for ``|e| >= none`` and a smoothstep in
between (tighter limits for points inside a sphere); the certified bounds are applied after it, so signs stay the sphere model's.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from .._config import meta_section
from ..errors import InvalidInputError
from ._cpu_first_order import DEPTH_FULL, DEPTH_NONE  # one definition for both engines


@dataclass(frozen=True)
class Blend:
    """``full``: |e| (rad) below which the estimate alone is used; ``none``: above which the network
    alone, for points outside every sphere (``e > 0``); ``inside_full`` / ``inside_none`` the same for
    points a sphere holds (``e < 0``), where the estimate degrades sooner (deep in a sphere ``n`` turns fast
    and the estimate's gradient grows far beyond 1). All 0 (the default): off. A model's JSON holds the
    values chosen for it on validation data (``experiments/ship.py``: ``choose_estimates``)."""

    full: float = 0.0
    none: float = 0.0
    inside_full: float = 0.0
    inside_none: float = 0.0

    def __post_init__(self) -> None:
        for lo, hi in ((self.full, self.none), (self.inside_full, self.inside_none)):
            if not (0.0 <= lo <= hi) or (hi > 0 and lo == hi) or (self.none > 0) != (hi > 0):
                raise InvalidInputError(f"first-order blend needs 0 <= full < none on both sides (or all 0), got {self}")

    @classmethod
    def from_meta(cls, meta: dict) -> "Blend":
        fields = ("full", "none", "inside_full", "inside_none")
        doc = meta_section(meta, "first_order", {k: (int, float) for k in fields}, f"{', '.join(fields)} to numbers")
        return cls(**doc) if doc else cls()

    def to_dict(self) -> dict:
        return {"full": self.full, "none": self.none, "inside_full": self.inside_full, "inside_none": self.inside_none}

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


def estimate(J: torch.Tensor, centres: torch.Tensor, radius: torch.Tensor, points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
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


def blended_and_gradient(robot, q: torch.Tensor, points: torch.Tensor, raw: torch.Tensor, moving: torch.Tensor, blend: Blend):
    """``v = w e + (1 - w) raw`` and ``dv/dq`` minus the ``(1 - w) grad raw`` term (the caller has the
    network's gradient), plus ``w``, for one point per configuration: one backward pass through the
    differentiable kinematics, float64 (the compiled kernel has the closed form)."""
    with torch.enable_grad():
        qd = q.detach().double().requires_grad_(True)
        dim = robot.workspace_dim
        centres = robot._packed(qd).transpose(1, 2)[:, moving, :dim]
        J = robot._sphere_jacobian(qd)[:, moving]
        e, x = estimate(J, centres, robot.sphere_radius.double()[moving], points.double())
        w = blend.weight(e, x)
        v = w * e + (1.0 - w) * raw.detach().double()  # raw held constant: its gradient is added outside
        (g,) = torch.autograd.grad(v.sum(), qd)
    return v.detach(), g, w.detach()
