"""``cssdf.SafeMPC``: the paper's safe MPC (§III-D, eq. mpc_problem) on the field, solved by OSQP.

Model ``q_{k+1} = q_k + dt u_k``; cost ``sum_k (x_k - r_k)^T Q (x_k - r_k) + u_k^T R u_k`` over x_1..x_H;
``|u| <= u_max``, joint limits on x_1..x_H; and per barrier term and k = 0..H-1 the linearised barrier
``grad phi(x_k)^T (x_{k+1} - x_k) >= dt (gamma - phi(x_k))``. A step runs in named stages, each with its
rule in docs/control.md ("Rules"):

1. ``_inputs``: the typed checks, the clouds (NaN rows dropped, optional voxels); the look-ahead's choice
   made so far replaces the reference (control/lookahead.py), never a row;
2. ``_measured_rows``: the field at the measured state only -- a barrier per term (the self term and each
   cloud, control/barrier.py), each asked with the truncation where its row can first bind
   (``truncations``), after the geometric screen (control/screen.py) has dismissed the terms certified
   beyond it and the points no truncated query can need; each cloud's further minima while the deadline
   allows;
3. ``_horizon_rows``: every predicted state's rows are the measured state's tangent planes, and a row is
   dropped where the field's 1-Lipschitz bound puts the predicted state beyond the term's truncation, so
   the field's cost of a step does not depend on H;
4. ``_solve``: the horizon QP (control/qp.py) within the deadline, else the one-step QP, else the smallest
   velocity meeting the deciding row (``SafeMPC``'s contract);
5. ``_think``: the look-ahead's next choice in what is left of the deadline, after the answer.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from .._arrays import as_points, check_float32_range, joint_vector, real_array
from ..errors import InvalidInputError, MissingDependencyError, NonFiniteInputError, ShapeError
from ..field.distance_field import DistanceField
from ..field.rules.composite import FAR
from ..robots.motion import motion_limits
from ..scenes.voxel import voxel_downsample, voxel_size
from .barrier import ClosingSpeed, MinimaRows, TermRows, nearby_minima, term_rows, unit_directions
from .config import COARSE_SHARE, KEYWORDS, LOOKAHEAD, MAX_DISTANCE_ABOVE, MPCConfig
from .lookahead import Lookahead
from .qp import Answer, SparseQP, solved
from .screen import Screen

RHO_SMOOTHING = 0.5  # weight of the newest closing-speed estimate
CLOSING_AHEAD = 0.2  # s: the closing speed is asked of the rows this far ahead only (docs/control.md)
CLOSING_LAG = 0.1  # s of closing a term's truncation covers beyond its row's reach (``truncations``)
ONE_STEP_S = 1e-3  # s of the deadline the horizon QP leaves for the one-step QP that answers if it fails
HORIZON_MIN_S = 2e-3  # s the horizon QP always gets, however late the step (its answer keeps the plan)
# points: a moving cloud smaller than this is asked out to max_distance itself under moving_truncation
# "coarse": a copy's query pays its first round (up to FIRST_ROUND network rows) beside the cloud's own, about
# what the whole query of so small a cloud costs (a 377-point circle passing 0.25-0.3 rad from planar2's arm, 120 steps:
# 2 018 network rows with a copy, 3 911 without; tests/control/test_mpc.py)
COARSE_FROM = 256
MOVING_S = 0.1  # s: a cloud whose content changed this recently counts as moving (its coarse copy is asked)

__all__ = ["LOOKAHEAD", "MPCConfig", "MPCInfo", "SafeMPC"]


@dataclass
class MPCInfo:
    """What the last ``step`` did: ``status`` (OSQP's, ``one-step (...)`` or ``fallback (...)``), the
    stages' times ``look_s`` / ``query_s`` (field) / ``solve_s`` (QP) and ``step_s`` (all), ``active`` (the
    k of safety rows at their bound, any term), ``phi`` (field at the measured state: the smallest term),
    ``index`` and ``cloud`` (its deciding point), ``rho`` (that term's closing speed, rad/s), ``asked``
    (field queries this step), ``cut`` (what the deadline cut this step: ``"lookahead"``,
    ``"qp"``, or ""); since ``reset``: ``fallbacks``, ``deadline_hits`` (steps with a cut),
    ``interior_point`` (QPs the stall solver answered) and ``steps``."""

    status: str = ""
    solve_s: float = 0.0
    query_s: float = 0.0
    look_s: float = 0.0
    step_s: float = 0.0
    active: list = field(default_factory=list)
    phi: float = math.nan
    index: int = -1  # the deciding point in its cloud (-1: the self term, -2: beyond the truncation)
    cloud: int = -1  # the cloud of that point (its place in step's list; -1: the self term decides)
    rho: float = 0.0
    asked: int = 0
    cut: str = ""
    fallbacks: int = 0
    deadline_hits: int = 0
    interior_point: int = 0
    steps: int = 0


@dataclass(frozen=True)
class Rows:
    """The safety rows of one step, term rows first then the further minima: ``g (P, H, n)`` unit
    directions, ``rhs (P, H)`` (-inf: inactive), ``c (P, H)`` the gain on ``x_k``, and what the answer
    needs: ``phi0 (P,)``, ``g0 (P, n)`` at the measured state, ``rho (T,)``, ``near`` (the term whose k = 0
    row is hard, None when every term is far), ``terms`` (``TermRows``)."""

    g: np.ndarray
    rhs: np.ndarray
    c: np.ndarray
    phi0: np.ndarray
    g0: np.ndarray
    far: np.ndarray
    rho: np.ndarray
    near: int | None
    terms: TermRows


def _solved(res) -> bool:
    """Solved, with a finite answer the controller can apply."""
    return solved(res) and res.x is not None and bool(np.all(np.isfinite(res.x)))


def _check_matrix(M, n: int, name: str) -> np.ndarray:
    """A cost weight: a finite symmetric positive semi-definite ``(n, n)`` matrix, or its ``(n,)`` diagonal
    (the QP is convex only then: a negative weight would reward moving away, or break OSQP's factorisation)."""
    if M is None:
        return None
    a = real_array(M, name, f"a number, a ({n},) diagonal or a ({n}, {n}) matrix")
    if a.ndim == 0:
        a = float(a) * np.eye(n)
    elif a.ndim == 1:
        a = np.diag(a)
    if a.shape != (n, n):
        raise ShapeError(f"{name} must be a finite ({n}, {n}) matrix or ({n},) diagonal, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise NonFiniteInputError(f"{name} holds NaN or inf")
    if not np.allclose(a, a.T, rtol=1e-9, atol=1e-12):
        raise InvalidInputError(f"{name} must be symmetric")
    low = float(np.linalg.eigvalsh(a).min())
    if low < -1e-9 * max(1.0, float(np.abs(a).max())):
        raise InvalidInputError(
            f"{name} must be positive semi-definite (a cost weight), its smallest eigenvalue is {low:.3g}"
        )
    return a


def _check_u_max(u_max, default: np.ndarray, n: int) -> np.ndarray:
    """``u_max``: None (the URDF's velocity limits), one number for every joint, or ``(n,)``; finite, > 0."""
    if u_max is None:
        return default
    a = real_array(u_max, "u_max", f"a number or ({n},) array of joint speeds > 0 (rad/s)")
    if a.shape not in ((), (n,)):
        raise ShapeError(f"u_max must be one number or shape ({n},) (the robot's {n} joints), got shape {a.shape}")
    if not np.all(np.isfinite(a)) or np.any(a <= 0):
        raise InvalidInputError(f"u_max must be positive and finite (rad/s), got {u_max!r}")
    return np.broadcast_to(a, (n,)).copy()


class SafeMPC:
    """The safe MPC on a ``DistanceField``: one ``step`` per control period ``dt``; ``reset`` before each
    episode. ``SafeMPC(field, config=MPCConfig(...))``, or ``SafeMPC(field, horizon=10, dt=0.01, ...)`` with
    ``MPCConfig``'s keys as keywords (the same config).

    Contract of ``step(q, reference, points)``: it returns ``u (n,)`` rad/s, finite and within ``[-u_max,
    u_max]``, to apply for the next ``dt``, and it never raises on account of the solver (bad input raises
    the typed errors of ``cssdf.errors``). ``u`` is the first of these that succeeds (``last_info.status``
    names it):

    1. the horizon QP solved with a finite answer: its ``u_0``. Every predicted state is held to the joint
       limits; the deciding term's k = 0 barrier row is hard, every other safety row soft (priced slack),
       so it is feasible wherever the one-step QP is;
    2. it failed (stalled, infeasible, or stopped by the deadline) and H > 1: the k = 0 rows alone, the
       H = 1 controller's QP, with the same hard row (status ``one-step (...)``);
    3. that failed too: the smallest velocity meeting the deciding term's k = 0 row, ``g^T u >= gamma +
       rho (1 + anticipation) - phi``, scaled into the velocity box (short of the row where it asks more
       than ``u_max`` allows), or zero where it already holds (status ``fallback (...)``); joint limits are
       not enforced on this answer.

    Answers 2 and 3 count in ``last_info.fallbacks`` and drop the plan. **Deadline**: a step spends at most about
    ``config.deadline`` (default 0.8 dt): the field's k = 0 rows of every term are always asked (they are what the
    answer's safety rests on) and so are its cloud's further minima; the look-ahead's choice gives up at its share,
    and the QPs stop at the deadline, each counted in ``last_info.cut`` / ``deadline_hits``. What the rows guarantee
    is the learned field's barrier, linearised, not the exact geometry's. ``reset`` sets the QPs up afresh, so an
    episode's answers depend on its own inputs only (on one machine). Rules and measurements: docs/control.md.
    """

    def __init__(self, field, config: MPCConfig | None = None, **keywords) -> None:
        if not isinstance(field, DistanceField):
            raise InvalidInputError(f"field must be a cssdf DistanceField, got {type(field).__name__}")
        unknown = sorted(set(keywords) - set(KEYWORDS))
        if unknown:
            raise InvalidInputError(f"unknown SafeMPC keywords: {', '.join(unknown)} (MPCConfig's keys: {KEYWORDS})")
        if config is None:
            config = MPCConfig(**keywords)
        elif not isinstance(config, MPCConfig):
            raise InvalidInputError(f"config must be an MPCConfig, got {type(config).__name__}")
        elif keywords:
            config = config.replace(**keywords)
        self.config = cfg = config
        robot = field.robot
        n = robot.dof
        lim = motion_limits(robot)
        self.field, self.robot, self.n, self.H, self.dt, self.gamma = field, robot, n, cfg.horizon, cfg.dt, cfg.gamma
        self.Q = _check_matrix(cfg.Q, n, "Q") if cfg.Q is not None else np.eye(n)
        self.R = _check_matrix(cfg.R, n, "R") if cfg.R is not None else 1e-3 * np.eye(n)
        self.u_max = _check_u_max(cfg.u_max, lim.velocity, n)
        # one step at the speed limit moves phi by at most dt |u_max| (phi is 1-Lipschitz): a term's k = 0
        # row cannot bind farther than gamma + dt |u_max| (+ its closing), so every truncation exceeds that
        self.reach = self.gamma + self.dt * float(np.linalg.norm(self.u_max))
        above = max(MAX_DISTANCE_ABOVE, 2 * (self.reach - self.gamma))  # a slow controller's step reaches far
        self.max_distance = self.gamma + above if cfg.max_distance is None else float(cfg.max_distance)
        if not self.max_distance > self.reach:
            raise InvalidInputError(
                f"max_distance must exceed gamma + dt |u_max| = {self.reach:.4f} rad (a closer truncation lets a "
                f"step at the speed limit cross the margin unseen), got {cfg.max_distance!r}"
            )
        self.voxel = None if cfg.voxel is None else voxel_size(cfg.voxel)
        body = robot.sphere_body.numpy()
        median_radius = float(np.median(robot.sphere_radius.numpy()[body >= 0]))
        # points closer than a sphere's radius give nearly the same row
        separation = median_radius if cfg.separation is None else cfg.separation
        self.minima, self.separation = cfg.minima, float(separation)
        self.coarse_voxel = voxel_size(COARSE_SHARE * median_radius if cfg.coarse_voxel is None else cfg.coarse_voxel)
        self.anticipation, self.deadline_s = cfg.anticipation, cfg.deadline
        if cfg.stall_solver == "clarabel":
            try:
                import clarabel  # noqa: F401  (an optional dependency: checked here, used in control/qp.py)
            except ImportError as exc:
                raise MissingDependencyError(
                    "stall_solver='clarabel' needs the ipm extra: pip install 'cssdf[ipm]'"
                ) from exc
        self._ahead = np.arange(self.H) * self.dt < CLOSING_AHEAD - 1e-9  # (H,): rows that ask the closing speed
        self._lower, self._upper = lim.lower, lim.upper
        self._closing = ClosingSpeed(self.dt, RHO_SMOOTHING)
        self._coarse_closing = ClosingSpeed(self.dt, RHO_SMOOTHING)  # the moving clouds' coarse copies
        self._screen = Screen(robot, field.fixed_links)
        self._screen.warm()
        self.lookahead = (
            None
            if cfg.lookahead is None
            else Lookahead(field, self.dt, self.H, self._lower, self._upper, self.u_max, self.gamma, cfg.lookahead)
        )
        self.reset()

    def reset(self) -> None:
        """Forget the episode: the last solution, the closing speeds, the counts, and OSQP's own state. The
        QPs are set up afresh because OSQP carries its last iterates and adapted step size into the next
        solve, which made a run's answer depend on the runs before it (docs/control.md, "reset forgets
        everything"); after ``reset`` the answers depend on the episode's own inputs only, on one machine."""
        self._u_prev: np.ndarray | None = None  # (H, n), the last solution
        self._closing.reset(0)
        self._coarse_closing.reset(0)
        self._unchanged = np.zeros(0, np.int64)  # per cloud, the steps since its content last changed
        self._screen.reset()
        self._last_clouds: list | None = None  # the last step's clouds (a term's closing speed where it enters)
        self._entry: np.ndarray | None = None
        self._qps: dict[tuple[int, int], SparseQP] = {}
        if self.lookahead is not None:
            self.lookahead.reset()
        self._qp_for(2 + self.minima)  # the self term and one cloud (and its minima): set up now, not in a step
        self.last_info = MPCInfo()

    # ---------------------------------------------------------------- stage 1: input
    def _inputs(self, q, reference, points) -> tuple:
        return joint_vector(q, self.n, "q"), self._reference(reference), self._clouds(points)

    def _reference(self, reference) -> np.ndarray:
        r = real_array(reference, "reference", f"({self.H}, {self.n}) joint values or one goal ({self.n},)")
        if r.shape == (self.n,):
            r = np.tile(r, (self.H, 1))
        if r.shape != (self.H, self.n):
            raise ShapeError(f"reference must have shape ({self.H}, {self.n}) or ({self.n},), got {r.shape}")
        if not np.all(np.isfinite(r)):
            raise NonFiniteInputError("reference holds NaN or inf")
        return r

    def _clouds(self, points) -> list:
        """``points`` -> one array (or None: nothing seen) per cloud."""
        if isinstance(points, (list, tuple)) and all(p is None or hasattr(p, "shape") for p in points):
            return [self._points(p) for p in points]
        return [self._points(points)]

    def _points(self, points) -> np.ndarray | None:
        if points is None:
            return None
        dim = self.robot.workspace_dim
        p64 = real_array(points, "points", f"a cloud (N, {dim}), a list of such clouds, or None", keep_float32=True)
        if p64.ndim != 2 or p64.shape[-1] != dim:
            as_points(p64, dim)  # raises the typed error
        if p64.dtype == np.float64:  # one value rule (the NaN / inf rows are dropped below, not refused)
            check_float32_range(np.where(np.isfinite(p64), p64, 0.0), "points")
        p = p64.astype(np.float32, copy=False)
        if not np.isfinite(p).all():  # a depth camera's invalid returns: dropped, not an error
            p = p[np.isfinite(p).all(axis=1)]
        if self.voxel is not None and len(p):
            p = voxel_downsample(p, self.voxel)
        return np.ascontiguousarray(p) if len(p) else None

    # ---------------------------------------------------------------- the step
    def step(self, q, reference, points) -> np.ndarray:
        """``q (n,)`` measured, ``reference (H, n)`` (x_1..x_H) or one goal ``(n,)``, ``points`` the cloud now:
        one ``(N, dim)`` array (any N, rows with NaN dropped), or a list / tuple of such clouds (e.g. the
        cell's static map and what the camera sees moving), each with barrier rows of its own ->
        ``u (n,)`` rad/s for the next ``dt`` (the class doc's contract)."""
        t0 = time.perf_counter()
        until = t0 + self.deadline_s
        q, ref, clouds = self._inputs(q, reference, points)
        info = self.last_info
        info.cut = ""
        given = ref
        if self.lookahead is not None:  # the choice made so far; the next is thought over after the QP
            self.lookahead.observe(clouds)
            ref = self.lookahead.apply(q, ref)
        t1 = time.perf_counter()
        measured, extra = self._measured_rows(q, clouds)
        u_prev = (
            np.zeros((self.H, self.n))
            if self._u_prev is None
            else np.concatenate([self._u_prev[1:], self._u_prev[-1:]])
        )
        rows = self._horizon_rows(q, self._prediction(q, u_prev), measured, extra)
        t2 = time.perf_counter()
        u = self._solve(q, ref, rows, u_prev, until)
        t3 = time.perf_counter()
        info.look_s = self._think(q, given, until)
        info.query_s, info.solve_s, info.step_s = t2 - t1, t3 - t2, time.perf_counter() - t0
        terms = rows.terms
        near = rows.near
        info.phi = float(terms.phi[near]) if terms.lead.any() else self.max_distance  # every term far
        info.rho = 0.0 if near is None else float(rows.rho[near])
        info.index = -2 if near is None else int(terms.index[near])
        info.cloud = -1 if near is None else near - 1
        info.asked = terms.asked + extra.asked + self._coarse_asked
        info.deadline_hits += bool(info.cut)
        info.steps += 1
        return u

    # ---------------------------------------------------------------- stage 5: the look-ahead
    def _think(self, q: np.ndarray, given: np.ndarray, until: float) -> float:
        """The look-ahead's choice in what is left of the deadline, after the answer (so it never delays
        one); it replaces the reference from the next step on. -> its seconds."""
        if self.lookahead is None:
            return 0.0
        t = time.perf_counter()
        self.lookahead.think(q, given[-1], until)
        if self.lookahead.deferred_now:
            self._cut("lookahead")
        return time.perf_counter() - t

    # ---------------------------------------------------------------- stage 2: the field at the measured state
    def truncations(self, rho: np.ndarray) -> np.ndarray:
        """Per term, the truncation it is asked with: ``gamma + dt |u_max| + (anticipation + dt +
        CLOSING_LAG) rho + truncation_margin``, at most ``max_distance``. Below ``gamma + dt |u_max| +
        (anticipation + dt) rho`` a term's k = 0 row can bind within one step at any velocity; the lag and
        the margin let ``rho`` build up from the term's answers before the row binds (docs/control.md,
        "Truncation")."""
        lag = self.anticipation + self.dt + CLOSING_LAG
        return np.minimum(self.reach + lag * np.asarray(rho) + self.config.truncation_margin, self.max_distance)

    def _measured_rows(self, q: np.ndarray, clouds: list) -> tuple[TermRows, MinimaRows]:
        rho = self._closing.current(1 + len(clouds))
        mode = self.config.moving_truncation
        moved = self._screen.changed(clouds)
        coarse, self._coarse_asked = None, 0
        if mode == "coarse":
            # a cloud that moved can close in at any speed: its closing speed is measured out to
            # max_distance on a coarse copy (at every step while the cloud changed within MOVING_S: a camera
            # slower than the loop holds its frame for a few steps), and it is asked from need with the
            # larger of the two speeds
            moved = self._moving(moved)
            coarse = self._coarse_rho(q, clouds, moved)
            tau = np.where(self._small_moving, self.max_distance, self.truncations(np.maximum(rho, coarse)))
        elif mode == "cap":
            # a cloud that moved since the last step is asked out to max_distance, so its closing speed is
            # known before its row binds (docs/control.md, "Truncation")
            tau = np.where(moved, self.max_distance, self.truncations(rho))
        else:
            tau = self.truncations(rho)
        terms = term_rows(self.field, q, clouds, tau, self._screen, self.max_distance)
        # the further minima are asked at every step, late or not: with them skipped past half the deadline
        # the UR5's arm met the table (docs/control.md, "Deadline")
        extra = nearby_minima(self.field, q, clouds, terms, tau, self.separation, self.minima)
        self._tau = tau
        self._entry = self._entry_closing(q, clouds, terms, tau)
        if coarse is not None:  # a moving cloud entering its truncation starts from its coarse speed at least
            entering = self._closing.entering(terms.far) & moved
            if entering.any():
                entry = np.full(len(tau), np.nan) if self._entry is None else self._entry
                self._entry = np.where(entering, np.fmax(entry, coarse), entry)
        self._last_clouds = clouds
        return terms, extra

    def _moving(self, changed: np.ndarray) -> np.ndarray:
        """``changed (T,)`` (``Screen.changed``) -> ``(T,)``: the clouds whose content changed within the last
        ``MOVING_S`` (a new count where the number of clouds changed)."""
        if len(self._unchanged) != len(changed):
            self._unchanged = np.full(len(changed), np.iinfo(np.int64).max // 2)
        self._unchanged = np.where(changed, 0, self._unchanged + 1)
        return self._unchanged * self.dt < MOVING_S - 1e-9

    def _coarse_rho(self, q: np.ndarray, clouds: list, moved: np.ndarray) -> np.ndarray:
        """``(T,)``: per term the closing speed of a moving (``moved``) cloud's copy downsampled to
        ``coarse_voxel`` (``scenes/voxel.py``), measured as the terms' own (``ClosingSpeed``) from its answers
        truncated at ``max_distance``; 0 for the self term, every cloud not moving and every one smaller
        than ``COARSE_FROM`` points (``_small_moving``: asked out to ``max_distance`` itself). The copy's
        value is its points' minimum, at least the cloud's; only its change from step to step is used: it
        sets how far out the cloud itself is asked (``truncations``) and where the cloud's term enters, its
        first closing speed (docs/control.md, "A moving cloud")."""
        T = 1 + len(clouds)
        phi, grad, far = np.full(T, self.max_distance), np.zeros((T, self.n)), np.ones(T, bool)
        self._small_moving = np.zeros(T, bool)
        x32 = q[None].astype(np.float32)
        for c, cloud in enumerate(clouds):
            if cloud is None or not moved[1 + c]:
                continue
            if len(cloud) < COARSE_FROM:  # asked out to max_distance itself: cheaper than a copy's query
                self._small_moving[1 + c] = True
                continue
            o = self.field.query(
                x32, voxel_downsample(cloud, self.coarse_voxel), max_distance=self.max_distance, self_term=False
            )
            self._coarse_asked += 1
            if int(np.asarray(o.index)[0]) != FAR:
                phi[1 + c] = float(np.asarray(o.distance, np.float64)[0])
                grad[1 + c] = np.asarray(o.gradient, np.float64)[0]
                far[1 + c] = False
        return self._coarse_closing.update(q, phi, unit_directions(grad), far)

    def _entry_closing(self, q: np.ndarray, clouds: list, terms: TermRows, tau: np.ndarray) -> np.ndarray | None:
        """Per cloud term entering its truncation this step: its closing speed from the last step's cloud,
        ``(phi(q, last) - phi(q, now)) / dt`` at the state now (the last cloud's value taken as the
        truncation where it is beyond it: a lower bound of the drop). Without it a term's closing speed
        starts from 0 where it enters, and builds up only from its answers below the truncation
        (docs/control.md, "Truncation"). NaN elsewhere; None where no term enters."""
        entering = self._closing.entering(terms.far)
        last = self._last_clouds
        if not entering[1:].any() or last is None or len(last) != len(clouds):
            return None
        entry = np.full(len(terms.phi), np.nan)
        for t in np.flatnonzero(entering[1:]) + 1:
            before = last[t - 1]
            if before is None:
                continue
            tt = float(tau[t])
            o = self.field.query(q[None].astype(np.float32), before, grad=False, max_distance=tt, self_term=False)
            was = tt if int(np.asarray(o.index)[0]) == FAR else float(np.asarray(o.distance, np.float64)[0])
            entry[t] = (was - terms.phi[t]) / self.dt
        return entry

    # ---------------------------------------------------------------- stage 3: the rows over the horizon
    def _prediction(self, q: np.ndarray, u_prev: np.ndarray) -> np.ndarray:
        """``(H, n)``: x_0 .. x_{H-1}, the last plan shifted and rolled forward from ``q``, in the limits."""
        xbar = q + self.dt * np.concatenate([np.zeros((1, self.n)), np.cumsum(u_prev[:-1], axis=0)])
        return np.clip(xbar, self._lower, self._upper)

    def _horizon_rows(self, q: np.ndarray, xbar: np.ndarray, terms: TermRows, extra: MinimaRows) -> Rows:
        """Each row of the measured state ``phi_p + g_p^T (x - q)`` (``g`` its unit direction) stands for
        ``phi`` at every predicted state (its tangent plane). The term leading eq. 4 now gets the paper's
        row, ``g^T u_k + g^T x_k >= gamma + rho A - phi_k(x)`` in the module's form; every other row only
        keeps ``x_{k+1}`` out of its margin (gain 1 / dt), never stricter than the paper's row (docs/control.md,
        "Rules"). A row at ``x_k`` is inactive where ``phi_p - |xbar_k - q| >= tau`` (phi is 1-Lipschitz: the
        term is beyond its truncation there) or where the term was far now."""
        T = len(terms.phi)
        H, dt = self.H, self.dt
        phi0 = np.concatenate([terms.phi, extra.phi])
        far0 = np.concatenate([terms.far, extra.far])
        g0 = unit_directions(np.concatenate([terms.grad, extra.grad]))
        # rho measured with the rows' own model, their unit directions (docs/control.md, the closing speed)
        rho = self._closing.update(q, terms.phi, g0[:T], terms.far, self._entry)
        owner = np.concatenate([np.arange(T), extra.term])
        lead = np.concatenate([terms.lead, np.zeros(len(extra.phi), bool)])
        rho_t = rho[owner][:, None] * self._ahead[None, :]  # (P, H)
        gq = g0 @ q
        phi_k = phi0[:, None] + g0 @ xbar.T - gq[:, None]  # (P, H): the tangent plane at each predicted state
        margin = self.gamma + rho_t * self.anticipation - phi_k
        c = np.where(lead[:, None] | (margin > 0), 1.0, 1.0 / dt)
        # phi_k(x_k) - gamma - rho A = -(margin) + g^T (x_k - xbar_k): the constant part moves to the right
        rhs = c * (self.gamma + rho_t * self.anticipation - phi0[:, None] + gq[:, None]) + rho_t
        rhs[:, 0] = c[:, 0] * (self.gamma + rho_t[:, 0] * self.anticipation - phi0) + rho_t[:, 0]
        reach = np.linalg.norm(xbar - q, axis=1)  # (H,): how far each predicted state is from now
        far = far0[:, None] | (phi0[:, None] - reach[None, :] >= self._tau[owner][:, None])
        rhs[far] = -np.inf
        lead0 = np.flatnonzero(terms.lead)
        near = int(lead0[0]) if lead0.size else None  # the term deciding phi now: its k = 0 row is hard
        g = np.broadcast_to(g0[:, None, :], (len(phi0), H, self.n))
        return Rows(g, rhs, c, phi0, g0, far, rho, near, terms)

    # ---------------------------------------------------------------- stage 4: the QPs
    def _solve(self, q: np.ndarray, ref: np.ndarray, rows: Rows, u_prev: np.ndarray, until: float) -> np.ndarray:
        """The three answers of the class doc. The horizon QP stops at the deadline less ``ONE_STEP_S``, but
        gets at least ``HORIZON_MIN_S``; the one-step QP that answers where it fails is never cut (~0.3 ms on
        the Panda): a step never falls back for want of time alone."""
        H, n, dt = self.H, self.n, self.dt
        info = self.last_info
        g, rhs, c, far, near = rows.g, rows.rhs, rows.c, rows.far, rows.near
        P = len(rows.phi0)
        status = "not started"
        # a QP's setup (once per row count and horizon, 15-45 ms for the Panda at H = 10-100) is not charged
        # to the deadline: it is not what a step costs once the controller runs
        t = time.perf_counter()
        horizon_qp, one_qp = self._qp_for(P), self._qp_for(P, 1)
        until += time.perf_counter() - t
        if H > 1:
            limit = max(until - ONE_STEP_S, time.perf_counter() + HORIZON_MIN_S)
            res = horizon_qp.solve(q, ref, g, rhs, u_prev.ravel(), near, c, limit)
            status = str(res.info.status)
            info.interior_point += isinstance(res, Answer) and res.x is not None
            if _solved(res):
                sol = res.x[: H * n].reshape(H, n)
                self._u_prev = sol
                x = q + dt * np.concatenate([np.zeros((1, n)), np.cumsum(sol[:-1], 0)])  # x_0..x_{H-1}
                lhs = np.einsum("tkn,kn->tk", g, sol) + c * np.einsum(
                    "tkn,kn->tk", g, np.concatenate([np.zeros((1, n)), x[1:]])
                )
                info.active = [int(k) for k in np.flatnonzero((~far & (lhs - rhs < 1e-4)).any(0))]
                info.status = status
                return np.clip(sol[0], -self.u_max, self.u_max)
        if H > 1:
            info.fallbacks += 1
            self._u_prev = None
            if "time" in status.lower():
                self._cut("qp")
                # stopped by the deadline, not failed: its last iterate is the next step's warm start (the
                # plan refined over steps), else every later step starts from zeros and stops short again
                if res.x is not None and np.all(np.isfinite(res.x)):
                    self._u_prev = np.clip(res.x[: H * n].reshape(H, n), -self.u_max, self.u_max)
        # the k = 0 rows alone: the H = 1 controller's QP (small and well posed); then the minimum-norm velocity
        warm = None if H > 1 else u_prev.ravel()
        one = one_qp.solve(q, ref[:1], g[:, :1], rhs[:, :1], warm, near, c[:, :1])  # never cut: the answer
        info.interior_point += isinstance(one, Answer) and one.x is not None
        if _solved(one):
            u = np.clip(one.x[:n], -self.u_max, self.u_max)
            if H == 1:
                self._u_prev = one.x[:n].reshape(1, n)
            info.status = str(one.info.status) if H == 1 else f"one-step ({status})"
            info.active = [0] if np.any(~far[:, 0] & (g[:, 0] @ u - rhs[:, 0] < 1e-4)) else []
            return u
        if H == 1:
            info.fallbacks += 1
            self._u_prev = None
            status = str(one.info.status)
        info.status = f"fallback ({status})"
        info.active = []
        if near is None:
            return np.zeros(n)
        return self._fallback(rows.phi0[near], rows.g0[near], rows.rho[near])

    def _cut(self, what: str) -> None:
        info = self.last_info
        info.cut = what if not info.cut else f"{info.cut}, {what}"

    def _qp_for(self, terms: int, horizon: int | None = None) -> SparseQP:
        """The QP for this many rows a state and ``horizon`` (default the controller's), built once (its
        OSQP factorisation kept) per pair."""
        H = self.H if horizon is None else horizon
        qp = self._qps.get((H, terms))
        if qp is None:
            cfg = self.config
            # the proximal term keeps the horizon's plan near the last one; H = 1 has no plan beyond the step
            # taken, and the one-step QP that answers when the plan failed has none to stay near
            prox = cfg.proximal if H == self.H > 1 else 0.0
            qp = self._qps[(H, terms)] = SparseQP(
                self.n, H, self.dt, self.Q, self.R, self.u_max, self._lower, self._upper, terms, prox,
                cfg.slack_price, cfg.max_iter, cfg.stall_solver,
            )  # fmt: skip
        return qp

    def _fallback(self, phi: float, g: np.ndarray, rho: float) -> np.ndarray:
        need = self.gamma + rho * (1 + self.anticipation) - phi  # g^T u >= need (g of unit length)
        if need <= 0:
            return np.zeros(self.n)
        n2 = float(g @ g)
        if n2 < 1e-12:
            return np.zeros(self.n)
        u = g * need / n2
        scale = np.max(np.abs(u) / self.u_max)
        return u / scale if scale > 1 else u
