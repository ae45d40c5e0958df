"""The paper's spatio-temporal trajectory optimisation (§III-D, eq. chap4-planing) with the safety
penalty ``M_s`` (eq. safety_penalty) from the field's values and gradients.

Variables: the interior control points and ``log T`` (durations stay positive); the end points are the
start and goal, the end velocities fixed (``v_start``, ``v_end``). Objective, each term named as in the paper:
  ``smooth * int |a|^2 + time * sum T + time_reg * sum (T_i - T_{i-1})^2 + length * sum |q_{i+1} - q_i|
  + safety * M_s``  plus quadratic penalties that keep the spline inside the joint box and the
velocity / acceleration limits (``limits`` weight; the returned trajectory meets the limits exactly by
a final uniform time scaling, planning/spline.py ``time_scale``). Solved by L-BFGS-B (scipy).

Decisions, and why:
- ``M_s`` is summed over ``samples_per_segment`` states of every segment (the paper sums over control
  points); a collision between two control points is then penalised too, and the verified output needs
  the whole motion free.
- The penalty is applied to ``x = phi - margin``: ``a exp(-alpha x)`` for ``x >= 0`` and
  ``exp(-x / d0) - 1 + a`` below, with ``a = 1 / (alpha d0)`` so that the two pieces meet with the same
  value and slope (the paper's pieces as printed do not meet; ours is C1).
- Field queries are truncated at ``margin + reach`` (``reach = 4 / alpha``: there the penalty is
  ``e^-4`` of its value at the margin): a state farther than that costs the field only its bound, and
  the penalty treats it as at the truncation, gradient 0; such a state is not asked again until it
  has moved ``reach / 2`` (``_Objective._clearance``).
"""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass, fields

import numpy as np
import torch
from scipy.optimize import minimize

from ..errors import InvalidInputError
from . import spline


@dataclass(frozen=True)
class OptimizerConfig:
    smooth: float = 1e-3
    time: float = 0.05
    time_reg: float = 0.1
    length: float = 1.0
    safety: float = 2.0
    limits: float = 100.0
    alpha: float = 60.0  # 1/rad: decay of the penalty outside the margin
    d0: float = 0.01  # rad: growth scale of the penalty inside the margin
    samples_per_segment: int = 4
    segment_length: float = 0.4  # rad: control points at most this far apart along the initial path
    max_segments: int = 16
    max_iterations: int = 25

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or v < 0:
                raise InvalidInputError(f"OptimizerConfig.{f.name} must be a finite number >= 0, got {v!r}")
        if self.alpha <= 0 or self.d0 <= 0 or self.segment_length <= 0 or self.samples_per_segment < 1 or self.max_segments < 1:
            raise InvalidInputError("OptimizerConfig: alpha, d0, segment_length must be > 0; samples_per_segment, max_segments >= 1")

    @classmethod
    def from_dict(cls, d: dict) -> "OptimizerConfig":
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise InvalidInputError(f"OptimizerConfig: unknown keys {unknown}; valid: {sorted(known)}")
        return cls(**d)

    @classmethod
    def from_yaml(cls, path: str | os.PathLike) -> "OptimizerConfig":
        from ..scenes.scene import _read_yaml

        doc = _read_yaml(path, "optimizer config")
        if not isinstance(doc, dict):
            raise InvalidInputError(f"{path}: expected a mapping of OptimizerConfig fields")
        return cls.from_dict(doc)

    def as_dict(self) -> dict:
        return asdict(self)

    @property
    def reach(self) -> float:
        return 4.0 / self.alpha


CLIP = 20.0  # the exponent beyond which the penalty inside the margin grows linearly


def penalty(x: np.ndarray, alpha: float, d0: float) -> tuple[np.ndarray, np.ndarray]:
    """``M(x)`` and ``dM/dx`` elementwise for ``x = phi - margin`` (module doc)."""
    a = 1.0 / (alpha * d0)
    out = a * np.exp(-alpha * np.maximum(x, 0.0))
    slope = -alpha * out
    inside = x < 0
    z = -x[inside] / d0
    e = np.exp(np.minimum(z, CLIP))
    out[inside] = e * (1 + np.maximum(z - CLIP, 0.0)) - 1 + a  # continued along its tangent past CLIP: no overflow, still C1
    slope[inside] = -e / d0
    return out, slope


def initial_knots(path: np.ndarray, segment_length: float, max_segments: int) -> np.ndarray:
    """Control points on the polyline ``path (K, dof)``: its vertices, each edge cut into pieces of at
    most ``segment_length`` (fewer when the total would pass ``max_segments``)."""
    L = np.linalg.norm(np.diff(path, axis=0), axis=1)
    step = max(segment_length, L.sum() / max_segments)
    pieces = np.maximum(1, np.ceil(L / step).astype(int))
    out = [path[:1]]
    for i, k in enumerate(pieces):
        t = np.arange(1, k + 1)[:, None] / k
        out.append(path[i] + t * (path[i + 1] - path[i]))
    return np.concatenate(out)


def initial_durations(knots: np.ndarray, velocity: np.ndarray) -> np.ndarray:
    """Each segment at half the slowest joint's share of its velocity limit."""
    return np.maximum(np.max(np.abs(np.diff(knots, axis=0)) / (0.5 * velocity), axis=1), 0.05)


class _Objective:
    def __init__(self, knots, limits, config: OptimizerConfig, clearance, margin: float, v_start, v_end) -> None:
        self.q0, self.q1 = torch.as_tensor(knots[0]), torch.as_tensor(knots[-1])
        self.dof = knots.shape[1]
        self.n = len(knots) - 1
        self.c = config
        self.clearance = clearance  # (states) -> (phi, grad phi), or None: the non-safe objective
        self.margin = margin
        self.lo, self.hi = torch.as_tensor(limits.lower), torch.as_tensor(limits.upper)
        self.vmax, self.amax = torch.as_tensor(limits.velocity), torch.as_tensor(limits.acceleration)
        self.vs, self.ve = torch.as_tensor(v_start, dtype=torch.float64), torch.as_tensor(v_end, dtype=torch.float64)
        S = config.samples_per_segment
        self.s = torch.arange(1, S + 1, dtype=torch.float64) / S
        self.evaluations = 0
        self.asked = 0  # states the field was asked about
        self._last: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self.last_terms: dict[str, float] = {}

    def _clearance(self, flat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The field at the samples, re-asked only where it can matter: a sample last seen at the
        truncation (``>= margin + reach``) that has moved less than ``reach / 2`` since is still ``>=
        margin + reach / 2`` (1-Lipschitz), where the penalty is below ``e^-2`` of its value at the
        margin; it keeps its last answer."""
        c = self.c
        far = self.margin + c.reach
        ask = np.ones(len(flat), dtype=bool)
        if self._last is not None:
            x0, phi0, _ = self._last
            ask = ~((phi0 >= far) & (np.linalg.norm(flat - x0, axis=1) < 0.5 * c.reach))
        if self._last is None:
            phi, grad = self.clearance(flat)
            self._last = (flat, phi, grad)
        elif ask.any():
            x0, phi, grad = (a.copy() for a in self._last)
            phi[ask], grad[ask] = self.clearance(flat[ask])
            x0[ask] = flat[ask]
            self._last = (x0, phi, grad)
        self.asked += int(ask.sum())
        return self._last[1], np.where((self._last[1] >= far)[:, None], 0.0, self._last[2])

    def unpack(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        inner = x[: (self.n - 1) * self.dof].reshape(self.n - 1, self.dof)
        q = torch.cat([self.q0[None], inner, self.q1[None]])
        return q, torch.exp(x[(self.n - 1) * self.dof :])

    def __call__(self, x_np: np.ndarray) -> tuple[float, np.ndarray]:
        self.evaluations += 1
        x = torch.tensor(x_np, dtype=torch.float64, requires_grad=True)
        q, T = self.unpack(x)
        c = self.c
        m = spline.knot_accelerations(q, T, self.vs, self.ve)
        X = spline.sample(q, m, T, self.s)  # (n, S, dof)
        V = spline.velocities(q, m, T, self.s)
        terms = {
            "smooth": c.smooth * spline.smoothness(m, T),
            "time": c.time * T.sum(),
            "time_reg": c.time_reg * ((T[1:] - T[:-1]) ** 2).sum(),
            "length": c.length * torch.sqrt(((q[1:] - q[:-1]) ** 2).sum(1) + 1e-12).sum(),
            "limits": c.limits * ((torch.relu(self.lo - X) ** 2).sum() * 100 + (torch.relu(X - self.hi) ** 2).sum() * 100
                                  + (torch.relu(V.abs() / self.vmax - 1) ** 2).sum() + (torch.relu(m.abs() / self.amax - 1) ** 2).sum()),
        }
        total = sum(terms.values())
        safety_value = 0.0
        if self.clearance is not None and c.safety > 0:
            phi, grad = self._clearance(X.detach().reshape(-1, self.dof).numpy())
            M, dM = penalty(phi - self.margin, c.alpha, c.d0)
            w = c.safety / c.samples_per_segment
            safety_value = w * float(M.sum())
            G = torch.as_tensor(w * dM[:, None] * grad).reshape(X.shape)
            total = total + (X * G).sum()  # d/dx of this surrogate is the penalty's gradient by the chain rule
        total.backward()
        self.last_terms = {k: float(v.detach()) for k, v in terms.items()} | {"safety": safety_value}
        value = sum(self.last_terms.values())
        return value, x.grad.numpy().copy()


def optimize(path: np.ndarray, limits, config: OptimizerConfig, clearance=None, margin: float = 0.0,
             v_start: np.ndarray | None = None, v_end: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, dict]:
    """Optimise a trajectory initialised on ``path (K, dof)`` (start and goal its ends). ``clearance``:
    ``states (M, dof) -> (phi (M,), grad (M, dof))`` (the field, truncated), or None for the non-safe
    objective (``safety = 0``). Returns control points ``(n + 1, dof)``, durations ``(n,)`` scaled within
    the limits, and ``info`` (``iterations``, ``evaluations``, ``costs``, ``time_scale``, ``converged``)."""
    dof = path.shape[1]
    v_start = np.zeros(dof) if v_start is None else np.asarray(v_start, np.float64)
    v_end = np.zeros(dof) if v_end is None else np.asarray(v_end, np.float64)
    knots = initial_knots(path, config.segment_length, config.max_segments)
    if len(knots) < 3:  # one segment has no free control point: split it
        knots = np.stack([knots[0], 0.5 * (knots[0] + knots[-1]), knots[-1]])
    T0 = initial_durations(knots, limits.velocity)
    obj = _Objective(knots, limits, config, clearance, margin, v_start, v_end)
    x0 = np.concatenate([knots[1:-1].ravel(), np.log(T0)])
    n_inner = (len(knots) - 2) * dof
    eps = 1e-6
    bounds = [(lo + eps, hi - eps) for _ in range(len(knots) - 2) for lo, hi in zip(limits.lower, limits.upper)]
    bounds += [(np.log(1e-3), np.log(1e3))] * (len(knots) - 1)
    x0[:n_inner] = np.clip(x0[:n_inner], [b[0] for b in bounds[:n_inner]], [b[1] for b in bounds[:n_inner]])
    res = minimize(obj, x0, jac=True, method="L-BFGS-B", bounds=bounds, options={"maxiter": int(config.max_iterations)})
    q, T = obj.unpack(torch.as_tensor(res.x))
    q, T = q.detach().numpy(), T.detach().numpy()
    m = spline.knot_accelerations(torch.as_tensor(q), torch.as_tensor(T), torch.as_tensor(v_start), torch.as_tensor(v_end)).numpy()
    k = spline.time_scale(q, m, T, limits.velocity, limits.acceleration)
    info = {"iterations": int(res.nit), "evaluations": obj.evaluations, "field_states": obj.asked, "converged": bool(res.success),
            "costs": obj.last_terms, "time_scale": k, "control_points": len(q)}
    return q, T * k, info
