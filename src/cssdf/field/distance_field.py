"""``DistanceField``: a trained CSSDF-Net bound to its robot — eq. 3 per point, eq. 4 per point set.

Exact rules shared by every query (field/rules/, docs/query.md):
- a point outside the robot's certified workspace bounds, or one whose certified C-space lower bound
  ``LB`` exceeds the self term, cannot be touched before the self term is met: its value is the self
  term ``d_s_hat = d_hat(q, virtual point)``;
- a point that collides in every configuration (inside a root-link sphere for every root-joint angle,
  and with ``fixed_links=True`` inside a sphere of a link no joint moves: groundtruth/everywhere.py):
  ``d_c = -cap``, so its value is ``-cap`` (or ``d_s_hat`` when that is negative: eq. 3 takes the max
  of two negatives);
- every other point: ``eq3(d_s_hat, clamp(d_hat(q, p), LB, UB))`` (the true d_c is >= LB > 0 when no
  sphere is near p, <= UB < 0 when one holds it);
- ``d_s_hat`` itself is clamped into the certified interval of the self term (rules/self_bounds.py).
The bounds make the sign of every answer the sphere model's own (docs/query.md, "Certified signs").
- a configuration more than ``cap`` outside its limits (``|q - clip(q)| > cap``, computed in float64) is
  answered by its self term alone, ``-|q - clip(q)|`` with index ``SELF`` (``pointwise``: that value
  for every point): no C-space distance below ``-cap`` is modelled, so the points' terms are not asked
  that far out, and the answer stays finite for every finite q on every engine. With
  ``self_term=False`` such a row is asked at ``clip(q) + cap (q - clip(q)) / |q - clip(q)|``.

Live settings (read at every query): ``engine``, ``margin``, ``blend``, ``escape``, ``fixed_links``, and
``model``: assigning a new model rebuilds the engines; in-place changes to its parameters or buffers
(an optimiser step, ``load_state_dict``) are seen at the next query through torch's version counters
(not changes through ``.data``, nor a parameter replaced by assignment: assign ``field.model`` again).
``robot``, ``cap`` and ``virtual_point`` are fixed by the model and read-only.
"""

from __future__ import annotations

import math
import numbers
import time
from typing import Any, NamedTuple

import numpy as np
import torch

from .._arrays import as_configurations, as_tensor, check_finite
from ..errors import InvalidInputError, PointDimensionError, ShapeError
from ..groundtruth.everywhere import FixedLinkSpheres
from ..net.model import CSSDFNet
from .engines.compiled import CompiledQuery
from .engines.torch_engine import TorchQuery
from .network import FastNet
from .minima import separated_minima
from .result import SELF, Candidates, FieldQuery, Minima, QueryStats
from .rules.culling import CullingBounds
from .rules.escape import Escape, EscapeSolver
from .rules.first_order import Blend
from .rules.point_classes import PointClasses
from .rules.reach import FILTER_FROM, ReachFilter
from .rules.self_bounds import SelfBounds

ENGINES = ("auto", "compiled", "torch")
# engine "auto" on the CPU: torch's batched matrix products beat the compiled kernel's per-row loops
# for an unculled query of many pairs and for batches of many configurations against clouds of up to
# ~2e4 points (measured: 64 x 1e3 points 12.6 vs 14.6 ms, 64 x 2e4 equal, 64 x 7e4 1.39 vs 1.18 s)
AUTO_TORCH_PAIRS = 4096
AUTO_TORCH_BATCH = 48
AUTO_TORCH_BATCH_POINTS = 20_000
AUTO_TORCH_MIN_POINTS = 1000
# pairs per block of pointwise(): its temporaries (bounds per pair and sphere, network activations) stay
# well under 1 GB (tests/field/test_pointwise.py) and the per-block overhead is < 2 % of the block's time
POINTWISE_PAIRS = 32_768
# the first compile of the field's kernels, as measured (``cssdf warmup`` with an empty cache, its field part:
# 120-160 s on a 2-core machine)
FIRST_COMPILE = "about 2-3 min on 2 cores"
DEFAULT_MARGIN = 0.0  # rad: extra allowance in the culling rules; exactness does not need one (docs/query.md)


def _check_type(name: str, value: Any, kind: type) -> None:
    if not isinstance(value, kind):
        raise InvalidInputError(f"{name} must be a {kind.__name__} instance, got {type(value).__name__}")


def _truncation(max_distance: float | None) -> float:
    """``max_distance`` as the engines take it: inf for none."""
    if max_distance is None:
        return float("inf")
    if isinstance(max_distance, bool) or not isinstance(max_distance, numbers.Real) or not max_distance > 0:
        raise InvalidInputError(f"max_distance must be a number > 0 (rad) or None, got {max_distance!r}")
    return float(max_distance)


class _BeyondCap(NamedTuple):
    """The rows of a query more than ``cap`` outside the limits: their indices, ``|q - clip(q)|`` and
    the unit direction ``(q - clip(q)) / |q - clip(q)|``."""

    rows: np.ndarray
    box: np.ndarray
    unit: np.ndarray


class _Setting:
    """A live setting of one type, checked when set (a typed error, the old value kept)."""

    def __init__(self, kind: type, doc: str) -> None:
        self.kind, self.__doc__ = kind, doc

    def __set_name__(self, owner, name: str) -> None:
        self.name = name

    def __get__(self, obj, owner=None):
        return self if obj is None else obj.__dict__["_" + self.name]

    def __set__(self, obj, value) -> None:
        _check_type(self.name, value, self.kind)
        obj.__dict__["_" + self.name] = value


class DistanceField:
    blend = _Setting(
        Blend, "The first-order blend near the robot (``Blend``; off by default, the shipped models set theirs)."
    )
    escape = _Setting(Escape, "The escape estimate where a sphere holds the point (``Escape``; off by default).")

    def __init__(
        self, model: CSSDFNet, robot, meta: dict | None = None, margin: float | None = None, engine: str = "auto"
    ) -> None:
        self._robot = robot
        self.meta = meta or {}
        self._device = torch.device("cpu")
        self._compiled = None
        self.model = model  # builds the inference network (checks dof and dim)
        self.margin = margin if margin is not None else self.meta.get("query_margin", DEFAULT_MARGIN)
        self.bounds = CullingBounds(robot)
        self._virtual_point = torch.tensor(robot.cspace.virtual_point, dtype=torch.float32)
        self._lower64, self._upper64 = robot.lower.double().numpy(), robot.upper.double().numpy()  # _beyond_cap
        self.fixed_links = False  # builds self.point_classes: points decided without the network
        self.fixed_link_spheres = FixedLinkSpheres(robot)  # to count the points set aside (the mount)
        self.self_bounds = SelfBounds(robot, self.cap)  # the certified interval of the self term
        self.blend = Blend.from_meta(self.meta)  # first-order estimate near the robot (rules/first_order.py)
        self.escape = Escape.from_meta(self.meta)  # escape estimate where a sphere holds p (rules/escape.py)
        self.solver = EscapeSolver(robot, self.bounds.moving)
        self._torch = TorchQuery(self)
        self._reach = None  # rules/reach.py, built at the first truncated query
        self.reach_filter = True
        self.engine = engine  # "auto": the compiled kernel on the CPU, torch elsewhere (docs/query.md)

    # ------------------------------------------------------------------ settings
    @property
    def robot(self):
        return self._robot

    @property
    def cap(self) -> float:
        """The C-space distance's bound (``robot.cspace.cap``): no value lies below ``-cap``."""
        return self._robot.cspace.cap

    @property
    def virtual_point(self) -> torch.Tensor:
        """``(dim,)``: the point whose value is the self term (paper eq. 2)."""
        return self._virtual_point

    @property
    def model(self) -> CSSDFNet:
        return self._model

    @model.setter
    def model(self, model: CSSDFNet) -> None:
        _check_type("model", model, CSSDFNet)
        robot = self._robot
        if model.cfg.dof != robot.dof or model.cfg.dim != robot.workspace_dim:
            raise InvalidInputError(
                f"model has dof {model.cfg.dof}, dim {model.cfg.dim}; "
                f"robot '{robot.name}' has dof {robot.dof}, dim {robot.workspace_dim}"
            )
        self._model = model.eval()
        self._rebuild_net()

    def _model_version(self) -> tuple:
        # the tensors are listed once per model (walking the modules costs ~60 us a query); a parameter
        # object replaced by assignment is not seen: assign ``field.model`` again after that
        m = self._model
        if getattr(self, "_tensors_of", None) is not m:
            self._tensors, self._tensors_of = [*m.parameters(), *m.buffers()], m
        return (m.training, *[t._version for t in self._tensors])

    def _rebuild_net(self) -> None:
        if self._device.type == "cpu":
            self.net = FastNet(self._model)
        else:  # fold on the CPU, then move, as .to() does: the same numbers on every device
            self.net = FastNet(self._model.cpu()).to(self._device)
            self._model.to(self._device)
        self._net_version = self._model_version()
        self._fv = None
        self._compiled = None  # the compiled engine packs the weights: repacked at the next query

    def _sync_model(self) -> None:
        if self._model_version() != self._net_version:  # the model changed in place
            self._model.eval()
            self._rebuild_net()

    @property
    def margin(self) -> float:
        """rad >= 0: extra allowance in the culling rules; any value gives the same answers (exact), a
        larger one evaluates more points."""
        return self._margin

    @margin.setter
    def margin(self, value: float) -> None:
        if isinstance(value, bool) or not isinstance(value, numbers.Real) or not 0 <= value < float("inf"):
            raise InvalidInputError(f"margin must be a finite number >= 0, got {value!r}")
        self._margin = float(value)

    @property
    def engine(self) -> str:
        return self._engine

    @engine.setter
    def engine(self, value: str) -> None:
        if value not in ENGINES:
            raise InvalidInputError(f"unknown engine '{value}'; valid: {', '.join(ENGINES)}")
        if value == "compiled" and self._device.type != "cpu":
            raise InvalidInputError(f"the compiled engine runs on the CPU; the field is on {self._device}")
        self._engine = value

    @property
    def fixed_links(self) -> bool:
        """Whether obstacle points are checked against the links no joint moves (the base link and links
        fixed to it). False (default): they are the robot's mount, like MoveIt's allowed-collision
        entries for the mounting; a stand or table under the base is not a collision, and
        ``QueryStats.set_aside`` counts the points those links hold. True: such a point collides in
        every configuration (``-cap``)."""
        return self._fixed_links

    @fixed_links.setter
    def fixed_links(self, value: bool) -> None:
        if not isinstance(value, bool):
            raise InvalidInputError(f"fixed_links must be True or False, got {value!r}")
        self._fixed_links = value
        self.point_classes = PointClasses(self._robot, fixed_links=value).to(self._device)
        self._compiled = None  # the compiled engine packs the rule's arrays: repacked at the next query
        self._reach = None  # and so does the reach filter

    @property
    def reach_filter(self) -> bool:
        """Whether a truncated query (``max_distance``) on the CPU first cuts the cloud to the points the
        spheres can reach (rules/reach.py): the same answers, value and index, for a fraction of the cost
        when the cloud is large and the configurations are near one another. True by default."""
        return self._reach_filter

    @reach_filter.setter
    def reach_filter(self, value: bool) -> None:
        if not isinstance(value, bool):
            raise InvalidInputError(f"reach_filter must be True or False, got {value!r}")
        self._reach_filter = value

    @property
    def dtype(self) -> torch.dtype:
        return torch.float32

    @property
    def device(self) -> torch.device:
        return self._device

    def to(self, device: str | torch.device) -> "DistanceField":
        try:
            device = torch.device(device)
        except (RuntimeError, TypeError) as exc:
            raise InvalidInputError(
                f"device must be a torch device or its name ('cpu', 'cuda'), got {device!r}"
            ) from exc
        if device.type == "meta":
            raise InvalidInputError("the field cannot move to the meta device (it holds no data to answer with)")
        if device.type != "cpu" and self._engine == "compiled":
            raise InvalidInputError(
                f"the compiled engine runs on the CPU; set field.engine = 'auto' or 'torch' before .to({device})"
            )
        self._model.to(device)
        self.net.to(device)  # folded on the CPU, then moved: the same numbers on every device
        self._net_version, self._fv, self._device = self._model_version(), None, device
        for part in (self.bounds, self.point_classes, self.fixed_link_spheres, self.self_bounds):
            part.to(device)
        self._virtual_point = self._virtual_point.to(device)
        return self

    def virtual_features(self) -> torch.Tensor:
        """``(1, W)``: the virtual point's first-layer features (q-independent: once per network)."""
        if self._fv is None:
            self._fv = self.net.p_features(self._virtual_point[None])
        return self._fv

    # --------------------------------------------------------------- validation
    def _configurations(self, q: Any):
        qt, kind = as_configurations(q, self._robot.dof)
        if qt.device != self._device:
            raise InvalidInputError(f"q is on {qt.device}, the field on {self._device}: move one with .to()")
        return qt, kind

    def _beyond_cap(self, qt: torch.Tensor) -> tuple["_BeyondCap | None", torch.Tensor]:
        """Rows more than ``cap`` outside the limits (module doc), or None when there is none (the common
        case costs one comparison), and ``q (B, dof)`` float32 for the engines, those rows moved to ``cap``
        outside along ``q - clip(q)``."""
        q64 = qt.detach().cpu().double().numpy()
        out = q64 - np.clip(q64, self._lower64, self._upper64)
        big = np.abs(out).max(-1) if out.size else np.zeros(len(q64))
        if not np.any(big > self.cap / math.sqrt(self._robot.dof)):  # else |q - clip(q)| <= cap in every row
            return None, qt.float()
        scale = np.where(big > 0, big, 1.0)
        box = scale * np.sqrt(((out / scale[:, None]) ** 2).sum(-1))  # |out| without overflow (up to float32's max)
        mask = box > self.cap
        if not mask.any():
            return None, qt.float()
        beyond = _BeyondCap(np.flatnonzero(mask), box[mask], out[mask] / box[mask, None])
        q_in = q64.copy()
        q_in[mask] = np.clip(q64[mask], self._lower64, self._upper64) + self.cap * beyond.unit
        return beyond, torch.from_numpy(q_in.astype(np.float32)).to(qt.device)

    @staticmethod
    def _beyond_cap_answer(beyond: "_BeyondCap", dist, idx, gradient) -> None:
        """The self term ``-|q - clip(q)|`` (index SELF, gradient ``-(q - clip) / |q - clip|``) in its rows."""
        rows = torch.from_numpy(beyond.rows).to(dist.device)
        dist[rows] = torch.from_numpy(-beyond.box).to(dist)
        idx[rows] = SELF
        if gradient is not None:
            gradient[rows] = torch.from_numpy(-beyond.unit).to(gradient)

    def _points(self, points: Any, batch: int) -> torch.Tensor | None:
        """``(N, dim)`` or ``(B, N, dim)`` -> ``(1 or B, N, dim)`` float32; None for no points."""
        if points is None:
            return None
        t, _ = as_tensor(points, "points")
        dim = self._robot.workspace_dim
        if t.ndim not in (2, 3):
            raise ShapeError(f"points must have shape (N, {dim}) or (B, N, {dim}), got {tuple(t.shape)}")
        if t.shape[-1] != dim:
            raise PointDimensionError(f"points are {t.shape[-1]}-D, the robot's workspace is {dim}-D")
        if t.ndim == 3 and t.shape[0] != batch:
            raise ShapeError(f"points has {t.shape[0]} point sets for {batch} configurations")
        if t.device != self._device:
            raise InvalidInputError(f"points are on {t.device}, the field on {self._device}: move one with .to()")
        check_finite(t, "points")
        return (t[None] if t.ndim == 2 else t).float()

    # ------------------------------------------------------------------ queries
    @torch.no_grad()
    def pointwise(self, q: Any, points: Any) -> Any:
        """``q (dof,) | (B, dof)``, ``points (N, dim) | (B, N, dim)`` -> ``d (B, N)`` (eq. 3, radians).

        Blocks of at most ``POINTWISE_PAIRS`` (configuration, point) pairs: the memory is bounded
        whatever the input and the time linear in ``B * N``."""
        self._sync_model()
        qt, kind = self._configurations(q)
        if points is None:
            raise InvalidInputError(
                "pointwise needs points (N, dim) or (B, N, dim); for the self term alone use query(q)"
            )
        pts = self._points(points, qt.shape[0])
        beyond, q32 = self._beyond_cap(qt)
        B, N = q32.shape[0], pts.shape[1]
        out = q32.new_empty(B, N)
        cols = max(1, min(N, POINTWISE_PAIRS))
        rows = max(1, POINTWISE_PAIRS // cols)
        for b0 in range(0, B, rows):
            for i0 in range(0, N, cols):
                pb = pts[:, i0 : i0 + cols] if pts.shape[0] == 1 else pts[b0 : b0 + rows, i0 : i0 + cols]
                out[b0 : b0 + rows, i0 : i0 + cols] = self._torch.pointwise(q32[b0 : b0 + rows], pb)
        if beyond is not None:  # beyond the cap: the self term for every point (module doc)
            out[torch.from_numpy(beyond.rows).to(out.device)] = torch.from_numpy(-beyond.box[:, None]).to(out)
        return kind.out(out.to(qt.dtype))

    def query(
        self,
        q: Any,
        points: Any = None,
        grad: bool = True,
        cull: bool = True,
        max_distance: float | None = None,
        self_term: bool = True,
    ) -> FieldQuery:
        """Eq. 4 over ``points`` (``None`` or empty: the self term only).

        ``q (dof,) | (B, dof)``; ``points (N, dim) | (B, N, dim)``. Returns ``distance (B,)``,
        ``gradient (B, dof)`` in joint units (None if ``grad=False``) and ``index (B,)`` of the deciding
        point (``SELF`` = -1: self-collision / joint limits decide). ``cull=False`` sends every point
        through the network (same answer, the baseline of the latency table). ``max_distance`` (rad,
        > 0): answers below it are exact; an answer that is not is certified ``>= max_distance`` and
        reported as ``max_distance`` with index ``FAR`` (-2) and gradient 0, which lets the culling skip
        every point provably that far (for controllers whose constraint is inactive beyond it).
        ``self_term=False``: eq. 4 over the points alone (the obstacles' own distance, for a controller
        that keeps a barrier per term); where no point can be met the answer is ``max_distance`` (or
        ``cap`` without one) with index ``FAR`` and gradient 0.
        """
        return self._query(q, points, grad, cull, max_distance, self_term, stats=False)[0]

    def query_with_stats(
        self,
        q: Any,
        points: Any = None,
        grad: bool = True,
        cull: bool = True,
        max_distance: float | None = None,
        self_term: bool = True,
    ) -> tuple[FieldQuery, QueryStats]:
        """``query`` and what it spent (``QueryStats``: network rows evaluated, points set aside)."""
        return self._query(q, points, grad, cull, max_distance, self_term, stats=True)

    @torch.no_grad()
    def _query(
        self, q: Any, points: Any, grad: bool, cull: bool, max_distance: float | None, self_term: bool, stats: bool
    ) -> tuple[FieldQuery, QueryStats | None]:
        tau = _truncation(max_distance)
        for name, v in (("grad", grad), ("cull", cull), ("self_term", self_term)):
            if not isinstance(v, (bool, np.bool_)):
                raise InvalidInputError(f"{name} must be a bool instance, got {type(v).__name__} {v!r}")
        grad, cull, self_term = bool(grad), bool(cull), bool(self_term)
        self._sync_model()
        qt, kind = self._configurations(q)
        pts = self._points(points, qt.shape[0])
        beyond, q32 = self._beyond_cap(qt)
        if pts is None:
            pts = q32.new_zeros(1, 0, self._robot.workspace_dim)  # no points: the self term only
        reached = self._reached(q32, pts, cull, tau)
        rows = pts if reached is None else torch.from_numpy(reached.points)
        if self._compiled_for(q32.shape[0], rows.shape[1], cull, tau):
            dist, idx, gradient, evaluated = self._compiled_engine()(
                q32, rows, grad, cull, tau, self_term, filtered=reached is not None
            )
        else:
            dist, idx, gradient, evaluated = self._torch(q32, rows, grad, cull, tau, self_term)
        if reached is not None:
            idx = torch.from_numpy(reached.cloud_index(idx.numpy()))
        if beyond is not None and self_term:
            self._beyond_cap_answer(beyond, dist, idx, gradient)
        res = FieldQuery(
            distance=kind.out(dist.to(qt.dtype)),
            gradient=kind.out(gradient.to(qt.dtype)) if grad else None,
            index=kind.out(idx),
        )
        if not stats:
            return res, None
        return res, QueryStats(
            evaluated=evaluated, set_aside=0 if self._fixed_links else self.fixed_link_spheres.count(pts)
        )

    @torch.no_grad()
    def candidates(self, q: Any, points: Any, max_distance: float) -> Candidates:
        """``q (B, dof)``, ``points (N, dim)`` -> ``Candidates``: per configuration, the points that a query
        truncated at ``max_distance`` can need (the reach filter's selection, docs/query.md; every point
        where it does not apply), as numpy arrays. A caller that asks several queries of subsets of the
        same points near the same configurations (a controller's rows for several nearby minima) selects
        once and masks with the sentinel."""
        qt, pts, tau = self._one_cloud(q, points, max_distance, "candidates")
        sentinel = self._sentinel()
        q32 = qt.float()
        reached = self._reached(q32, pts, True, tau)
        if reached is None:
            B, N = q32.shape[0], pts.shape[1]
            return Candidates(
                np.broadcast_to(pts.numpy(), (B, N, pts.shape[2])).copy(), np.tile(np.arange(N), (B, 1)), sentinel
            )
        return Candidates(reached.points, reached.index, sentinel)

    def minima(
        self, q: Any, points: Any, away: Any, separation: float, count: int, max_distance: float, grad: bool = True
    ) -> Minima:
        """``q (B, dof)``, ``points (N, dim)``, ``away (B, dim)`` -> ``Minima`` (numpy): per configuration
        ``count`` minima of the cloud alone, each the deciding point once the points within ``separation``
        (m) of ``away[b]`` and of the minima before it are left out, truncated at ``max_distance`` (rad,
        finite). Each is the answer of ``query(q[b], masked cloud, max_distance=..., self_term=False)``;
        the compiled engine evaluates every network row once for all of them (field/minima.py)."""
        self._sync_model()
        return separated_minima(self, q, points, away, separation, count, max_distance, grad)

    def _one_cloud(self, q: Any, points: Any, max_distance: float | None, what: str) -> tuple:
        """``candidates`` and ``minima``'s input: ``(q (B, dof), points (1, N, dim), tau)``, one cloud and a
        finite truncation, or the typed error naming ``what``."""
        tau = _truncation(max_distance)
        if tau == float("inf"):
            raise InvalidInputError(f"{what} needs a finite max_distance")
        qt, _ = self._configurations(q)
        pts = self._points(points, qt.shape[0])
        if pts is None or pts.shape[0] != 1:
            raise ShapeError(
                f"{what} takes one cloud (N, {self._robot.workspace_dim}), "
                f"got {None if pts is None else tuple(pts.shape)}"
            )
        return qt, pts, tau

    def _sentinel(self) -> np.ndarray:
        """A point no sphere can reach (the reach filter's): its value is the self term's."""
        if self._reach is None:
            self._reach = ReachFilter(self)
        return self._reach.sentinel

    def _reached(self, q32: torch.Tensor, pts: torch.Tensor, cull: bool, tau: float):
        """The reach filter's rows (rules/reach.py) where it applies, else None."""
        if not (
            self._reach_filter
            and cull
            and tau < float("inf")
            and self._device.type == "cpu"
            and pts.shape[0] == 1
            and pts.shape[1] >= FILTER_FROM
        ):
            return None
        if self._reach is None:
            self._reach = ReachFilter(self)
        return self._reach.select(q32.numpy(), pts[0].numpy(), tau + self._margin)

    def warmup(self, quiet: bool = False) -> float:
        """Compile (or load from numba's on-disk cache) the CPU kernels the queries use, now instead of in
        the first query: about 2-3 min on 2 cores once after installing (``make`` does it at install: ``cssdf warmup``),
        well under a second afterwards. One line is printed unless ``quiet``; returns the seconds spent. On
        another device there is nothing to do."""
        if self._device.type != "cpu":
            return 0.0
        if not quiet:
            print(
                f"cssdf: preparing the field's compiled CPU kernels ({FIRST_COMPILE} on first use "
                "after installing, then cached)",
                flush=True,
            )
        t0 = time.perf_counter()
        self._sync_model()
        robot = self._robot
        held = robot.spheres(robot.home[None])[0, self.bounds.moving[-1], : robot.workspace_dim]  # inside a sphere
        pts = torch.stack([held, self.point_classes.p_upper - 1e-3])[None]
        q = robot.home[None].float()
        engine = self._compiled_engine()
        engine(q, pts, True, True)  # one configuration: the serial path, the escape, the gradient
        engine(q.repeat(8, 1), pts, True, True)  # a batch: the threaded path
        self._reached(q, pts[:, :1].repeat(1, FILTER_FROM, 1), True, 0.1)  # the reach filter's kernel
        engine.minima(q, pts, pts[0, :1].numpy(), 0.05, 2, 0.3)  # the separated minima's kernel
        dt = time.perf_counter() - t0
        if not quiet:
            print(f"cssdf: kernels ready ({dt:.1f} s)", flush=True)
        return dt

    def _compiled_for(self, batch: int, points: int, cull: bool, tau: float = float("inf")) -> bool:
        if self._device.type != "cpu" or self._engine == "torch":
            return False
        if self._engine == "compiled":
            return True
        if not cull and batch * points > AUTO_TORCH_PAIRS:
            return False
        # the first-order blend costs the torch path a Jacobian per configuration and a backward pass
        # (measured, 64 x 1e3 points with the gradient: torch 33.5 ms, compiled 15.4 ms): compiled. A
        # truncated query leaves the kernel little to evaluate, and few points leave torch's per-operation
        # cost uncovered (planar2, 50 configurations x 24 points with the gradient and a truncation:
        # torch 133 ms median): compiled too
        if cull and (tau < float("inf") or points < AUTO_TORCH_MIN_POINTS):
            return True
        return self.blend.on or batch < AUTO_TORCH_BATCH or points > AUTO_TORCH_BATCH_POINTS

    def _compiled_engine(self):
        if self._compiled is None:
            self._compiled = CompiledQuery(self)
        return self._compiled
