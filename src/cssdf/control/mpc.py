"""``cssdf.SafeMPC``: the paper's safe MPC (§III-D, eq. mpc_problem) on the field, solved by OSQP.

Model ``q_{k+1} = q_k + dt u_k``; cost ``sum_k (x_k - r_k)^T Q (x_k - r_k) + u_k^T R u_k`` over x_1..x_H;
``|u| <= u_max`` (URDF velocity limits), joint limits on x_1..x_H; and per k = 0..H-1 the linearised
barrier of the paper, ``grad phi(x_k)^T (x_{k+1} - x_k) >= dt (gamma - phi(x_k))``. The rules, each with
its reason in docs/control.md ("Rules"):

- a barrier per term of eq. 4 -- the self term and each cloud ``step`` is given -- and per cloud up to
  ``minima`` further separated minima (control/barrier.py). The term leading eq. 4 at ``x_k`` gets the
  paper's row; every other row only keeps ``x_{k+1}`` out of its margin, is asked with a truncation just
  beyond where it could bind (``_tau_other``), and is never stricter than the paper's row;
- the rows are linearised about the predicted states ``xbar_k`` (the last solution shifted, rolled
  forward from the measured state; k = 0 is the measured state against the cloud just received); the
  leading term's k = 0 row is hard, every other row has a slack (control/qp.py); H = 1 is the k = 0 rows;
- per term a closing speed ``rho`` (rad/s), measured with the rows' own unit-direction model of the
  motion, is added to every row, and the margin grows by ``rho * anticipation``; the closing speed and
  the further minima are asked at the states within ``minima_ahead`` of now only;
- the field is asked with the truncation ``max_distance`` (default ``gamma + 0.3`` rad): rows beyond it
  are inactive;
- the look-ahead (``lookahead``, control/lookahead.py) may replace the reference, never a row;
- ``proximal``, ``slack_price``, ``max_iter``, ``stall_solver`` and ``voxel`` are opt-in variants
  (docs/control.md, "Options measured and left off").

What ``step`` returns, and what it does when the QP fails: ``SafeMPC``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from .._arrays import as_points, check_count, check_float32_range, check_number, joint_vector, real_array
from ..errors import InvalidInputError, MissingDependencyError, NonFiniteInputError, ShapeError
from ..field.distance_field import DistanceField
from ..robots.motion import motion_limits
from ..scenes.voxel import voxel_downsample, voxel_size
from .barrier import ClosingSpeed, nearby_minima, term_rows, unit_directions
from .lookahead import Lookahead
from .qp import MAX_ITER, STALL_SOLVERS, Answer, SparseQP, solved

GAMMA = 0.05  # rad: the default margin of the barrier
RHO_SMOOTHING = 0.5  # weight of the newest closing-speed estimate
TRUNCATION_ABOVE = 0.3  # rad above gamma (module doc)
ANTICIPATION = 0.1  # s: the margin grows by rho * anticipation (rad) while obstacles close in (docs/control.md)
OTHER_ABOVE = 0.02  # rad: a non-leading term is asked this far beyond where its row could bind (_tau_other)
MINIMA = 3  # further minima per cloud with rows of their own (control/barrier.py nearby_minima)
MINIMA_AHEAD = 0.2  # s: the further minima get rows at the predicted states this far ahead only (module doc)
LOOKAHEAD = 2.0  # s: the look-ahead's span by default (module doc); None: off
PROXIMAL = 0.0  # (rad/s)^-2: weight keeping the plan near the last one (module doc); 0: none


@dataclass
class MPCInfo:
    """What the last ``step`` did: ``status`` (OSQP's, or "fallback"), ``solve_s`` (QP), ``query_s``
    (field), ``active`` (the k of safety rows at their bound, any term), ``phi`` (field at the measured
    state: the smallest term), ``index`` and ``cloud`` (its deciding point), ``rho`` (that term's
    closing speed, rad/s), ``fallbacks`` (since ``reset``), ``interior_point`` (QPs the stall solver
    answered since ``reset``), ``steps``."""

    status: str = ""
    solve_s: float = 0.0
    query_s: float = 0.0
    active: list = field(default_factory=list)
    phi: float = math.nan
    index: int = (
        -1
    )  # the point deciding phi at the measured state, in its cloud (-1: the self term, -2: beyond the truncation)
    cloud: int = -1  # the cloud of that point (its place in step's list; -1: the self term decides)
    rho: float = 0.0
    fallbacks: int = 0
    interior_point: int = 0
    steps: int = 0
    lookahead_s: float = 0.0


def _solved(res) -> bool:
    """Solved, with a finite answer the controller can apply."""
    return solved(res) and res.x is not None and bool(np.all(np.isfinite(res.x)))


def _check_matrix(M, n: int, name: str) -> np.ndarray:
    """A cost weight: a finite symmetric positive semi-definite ``(n, n)`` matrix, or its ``(n,)`` diagonal
    (the QP is convex only then: a negative weight would reward moving away, or break OSQP's factorisation)."""
    if M is None:
        return None
    a = real_array(M, name, f"a ({n}, {n}) matrix or ({n},) diagonal")
    if a.ndim == 1:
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
    """The safe MPC on a ``DistanceField``: one ``step`` per control period ``dt``; ``reset`` before each episode.

    ``step(q, reference, points)`` returns ``u (n,)`` rad/s (numpy) to apply for the next ``dt``, within
    ``[-u_max, u_max]`` whatever happens in the solver. It is the first of these that succeeds, and
    ``last_info.status`` names it:

    1. the horizon QP solved with a finite answer (status OSQP's own): its ``u_0``, clipped into the
       velocity box. Every predicted state is held to the joint limits; the deciding term's k = 0 barrier
       row is hard, every other safety row soft (priced slack), so the horizon QP is feasible wherever the
       one-step QP below is, and fails only by stalling where predicted rows conflict;
    2. it failed (stalled or infeasible) and H > 1: the k = 0 rows alone, the H = 1 controller's QP, with
       the same hard row (status ``one-step (...)``);
    3. that failed too, or H = 1: the smallest velocity meeting the deciding term's k = 0 row,
       ``g^T u >= gamma + rho (1 + anticipation) - phi``, scaled into the velocity box (so short of the row
       where the row asks more than ``u_max`` allows), or zero where the row already holds or the term has
       no gradient (status ``fallback (...)``). Joint limits are not enforced on this answer.

    Answers 2 and 3 add one to ``last_info.fallbacks`` and drop the plan, so the next step starts afresh.
    ``last_info`` (``MPCInfo``) also gives the QP and field times, the safety rows at their bound, ``phi`` at
    the measured state with its deciding point and cloud, and that term's closing speed. The solver never
    raises; bad input does (typed errors of ``cssdf.errors``). What the rows guarantee is the learned
    field's barrier, linearised, not the exact geometry's. ``reset`` sets the QPs up afresh, so an
    episode's answers depend on its own inputs only (on one machine). Rules and measurements:
    docs/control.md.
    """

    def __init__(
        self,
        field,
        horizon: int = 10,
        dt: float = 0.01,
        gamma: float = GAMMA,
        Q=None,
        R=None,
        u_max=None,
        max_distance: float | None = None,
        voxel: float | None = None,
        minima: int = MINIMA,
        separation: float | None = None,
        minima_ahead: float | None = MINIMA_AHEAD,
        proximal: float = PROXIMAL,
        anticipation: float = ANTICIPATION,
        slack_price: float | None = None,
        max_iter: int = MAX_ITER,
        stall_solver: str | None = None,
        lookahead: float | None = LOOKAHEAD,
    ) -> None:
        if not isinstance(field, DistanceField):
            raise InvalidInputError(f"field must be a cssdf DistanceField, got {type(field).__name__}")
        check_count("horizon", horizon, 1)
        check_number("dt", dt, True, "s")
        check_number("gamma", gamma, True, "rad")  # the paper's gamma > 0: at 0 the barrier lets phi reach the boundary
        robot = field.robot
        n = robot.dof
        lim = motion_limits(robot)
        self.field, self.robot, self.n, self.H, self.dt, self.gamma = field, robot, n, horizon, float(dt), float(gamma)
        self.Q = _check_matrix(Q, n, "Q") if Q is not None else np.eye(n)
        self.R = _check_matrix(R, n, "R") if R is not None else 1e-3 * np.eye(n)
        self.u_max = _check_u_max(u_max, lim.velocity, n)
        # a row must come back before a step at the speed limit can cross the margin: phi is 1-Lipschitz, so
        # the truncation must exceed gamma + dt |u_max| (docs/control.md, "Truncation")
        reach = self.gamma + self.dt * float(np.linalg.norm(self.u_max))
        if max_distance is None:
            self.max_distance = self.gamma + max(TRUNCATION_ABOVE, 2 * (reach - self.gamma))
        else:
            check_number("max_distance", max_distance, True, "rad")
            if not max_distance > reach:
                raise InvalidInputError(
                    f"max_distance must exceed gamma + dt |u_max| = {reach:.4f} rad (a closer truncation lets a step "
                    f"at the speed limit cross the margin unseen), got {max_distance!r}"
                )
            self.max_distance = float(max_distance)
        self.voxel = None if voxel is None else voxel_size(voxel)
        check_count("minima", minima, 0)
        if separation is None:  # points closer than a sphere's radius give nearly the same row
            body = robot.sphere_body.numpy()
            separation = float(np.median(robot.sphere_radius.numpy()[body >= 0]))
        check_number("separation", separation, True, "m")
        self.minima, self.separation = minima, float(separation)
        if minima_ahead is not None:
            check_number("minima_ahead", minima_ahead, True, "s")
        self.minima_ahead = minima_ahead
        check_number("proximal", proximal, False, "(rad/s)^-2")
        self.proximal = float(proximal)
        check_number("anticipation", anticipation, False, "s")
        self.anticipation = float(anticipation)
        if slack_price is not None:
            check_number("slack_price", slack_price, True, "per rad/s")
        self.slack_price = slack_price
        check_count("max_iter", max_iter, 1)
        self.max_iter = max_iter
        if stall_solver is not None and stall_solver not in STALL_SOLVERS:
            raise InvalidInputError(
                f"stall_solver must be None or one of {', '.join(STALL_SOLVERS)}, got {stall_solver!r}"
            )
        if stall_solver == "clarabel":
            try:
                import clarabel  # noqa: F401
            except ImportError as exc:
                raise MissingDependencyError(
                    "stall_solver='clarabel' needs the ipm extra: pip install 'cssdf[ipm]'"
                ) from exc
        self.stall_solver = stall_solver
        # the states x_0 .. x_{K-1} within minima_ahead of now (x_0 always): the further minima's rows
        # and the closing speed
        self._ahead_states = (
            horizon if minima_ahead is None else max(1, min(horizon, math.ceil(minima_ahead / self.dt - 1e-9)))
        )
        self._ahead = np.arange(horizon) < self._ahead_states  # (H,): the states asked the closing speed
        self._lower, self._upper = lim.lower, lim.upper
        self._closing = ClosingSpeed(self.dt, RHO_SMOOTHING)
        if lookahead is not None:
            check_number("lookahead", lookahead, True, "s")
        self.lookahead = (
            None
            if lookahead is None
            else Lookahead(field, self.dt, horizon, self._lower, self._upper, self.u_max, self.gamma, float(lookahead))
        )
        self.reset()

    def reset(self) -> None:
        """Forget the episode: the last solution, the closing speeds, the counts, and OSQP's own state. The
        QPs are set up afresh (15-45 ms each for the Panda at H = 10-100) because OSQP carries its last
        iterates and adapted step size into the next solve, which made a run's answer depend on the runs
        before it; zeroing the iterates and step size in place still left answers 1e-12 apart, which a
        run at a bifurcation amplifies (docs/control.md, "reset forgets everything"). After ``reset``
        the answers depend on the episode's own inputs only, on one machine (tests/control/test_mpc.py)."""
        self._u_prev: np.ndarray | None = None  # (H, n), the last solution
        self._closing.reset(0)
        self._qps: dict[tuple[int, int], SparseQP] = {}
        if self.lookahead is not None:
            self.lookahead.reset()
        self._qp_for(
            2 + self.minima
        )  # the self term and one cloud (and its minima): the common case, set up now rather than in the first step
        self.last_info = MPCInfo()

    # ---------------------------------------------------------------- input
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
        # a depth camera's invalid returns: dropped, not an error (the row-wise test alone costs ~0.4 ms on
        # 8 257 points: only when needed)
        if not np.isfinite(p).all():
            p = p[np.isfinite(p).all(axis=1)]
        if self.voxel is not None and len(p):
            p = voxel_downsample(p, self.voxel)
        return np.ascontiguousarray(p) if len(p) else None

    # ---------------------------------------------------------------- step
    def step(self, q, reference, points) -> np.ndarray:
        """``q (n,)`` measured, ``reference (H, n)`` (x_1..x_H) or one goal ``(n,)``, ``points`` the cloud now:
        one ``(N, dim)`` array (any N, rows with NaN dropped), or a list / tuple of such clouds (e.g. the
        cell's static map and what the camera sees moving), each with barrier rows of its own ->
        ``u (n,)`` rad/s for the next ``dt``."""
        q = joint_vector(q, self.n, "q")
        ref = self._reference(reference)
        clouds = self._clouds(points)
        H, n, dt = self.H, self.n, self.dt
        lookahead_s = 0.0
        if self.lookahead is not None:
            t_look = time.perf_counter()
            ref = self.lookahead.reference(q, ref, clouds)
            lookahead_s = time.perf_counter() - t_look
        u_prev = np.zeros((H, n)) if self._u_prev is None else np.concatenate([self._u_prev[1:], self._u_prev[-1:]])
        xbar = q + dt * np.concatenate([np.zeros((1, n)), np.cumsum(u_prev[:-1], axis=0)])  # (H, n): x_0..x_{H-1}
        xbar = np.clip(xbar, self._lower, self._upper)
        t0 = time.perf_counter()
        tau_other = self._tau_other(self._closing.current(1 + len(clouds)))
        terms = term_rows(self.field, xbar, clouds, self.max_distance, tau_other)
        extra = nearby_minima(
            self.field, xbar, clouds, terms, tau_other, self.separation, self.minima, self._ahead_states
        )
        query_s = time.perf_counter() - t0
        T = len(terms.phi)
        # rows: the terms, then each cloud's further minima with their cloud's closing speed
        phi, far = np.concatenate([terms.phi, extra.phi]), np.concatenate([terms.far, extra.far])
        g = unit_directions(np.concatenate([terms.grad, extra.grad]))
        # rho measured with the rows' own model, their unit directions (docs/control.md, the closing speed)
        rho = self._closing.update(q, terms.phi[:, 0], g[:T, 0], terms.far[:, 0])
        owner = np.concatenate([np.arange(T), extra.term])
        # the closing speed at x_0 .. x_{K-1} only, as the further minima (docs/control.md, minima_ahead)
        rho_t = rho[owner][:, None] * self._ahead[None, :]  # (rows, H)
        margin = self.gamma + rho_t * self.anticipation - phi  # (rows, H)
        # the term deciding phi at x_k: the paper's barrier, g^T u_k >= margin + rho (phi may approach gamma at
        # 1/s); every other term: only x_{k+1} kept out of its margin, g^T u_k >= margin / dt + rho, but never
        # stricter than the paper's row: inside its margin (margin > 0) that one-step row asks to leave it
        # within one step, which no velocity can where two terms sit together (a replayed planar2 run, arm
        # between its joint limit and the square: 5 rad/s asked of a 2 rad/s arm, slacked, and the slack
        # traded against the other rows), so there it gets the paper's row too (equal at margin = 0). A
        # further minimum never leads: its point is not the one deciding eq. 4 (the paper's row on it at any
        # distance held a planar2 arm back from passing in front of the square until the square cornered it)
        lead = np.concatenate([terms.lead, np.zeros_like(extra.far)])
        c = np.where(
            lead | (margin > 0), 1.0, 1.0 / dt
        )  # the gain on phi(x_k) - gamma; phi(x_k) ~ phi_tk + g^T (x_k - xbar_k)
        rhs = c * margin + rho_t + c * np.einsum("tkn,kn->tk", g, xbar)
        rhs[:, 0] -= c[:, 0] * (g[:, 0] @ q)  # x_0 = q = xbar_0: the x term is a constant
        rhs[far] = -np.inf  # beyond the truncation: inactive rows
        lead0 = np.flatnonzero(terms.lead[:, 0])
        near = (
            int(lead0[0]) if lead0.size else int(np.argmin(phi[:, 0]))
        )  # the term deciding phi now: its k = 0 row is hard
        hard = None if far[near, 0] else near
        t1 = time.perf_counter()
        res = self._qp_for(len(phi)).solve(q, ref, g, rhs, u_prev.ravel(), hard, c)
        status = str(res.info.status)
        info = self.last_info
        info.interior_point += isinstance(res, Answer)  # the stall solver answered (control/qp.py)
        if _solved(res):
            sol = res.x[: H * n].reshape(H, n)
            u = np.clip(sol[0], -self.u_max, self.u_max)
            self._u_prev = sol
            x = q + dt * np.concatenate([np.zeros((1, n)), np.cumsum(sol[:-1], 0)])  # x_0..x_{H-1}
            lhs = np.einsum("tkn,kn->tk", g, sol) + c * np.einsum(
                "tkn,kn->tk", g, np.concatenate([np.zeros((1, n)), x[1:]])
            )
            info.active = [int(k) for k in np.flatnonzero((~far & (lhs - rhs < 1e-4)).any(0))]
        else:
            info.fallbacks += 1
            self._u_prev = None
            # H > 1: the k = 0 rows alone, the H = 1 controller's QP (small and well posed);
            # then the minimum-norm velocity
            one = (
                self._qp_for(len(phi), 1).solve(q, ref[:1], g[:, :1], rhs[:, :1], None, hard, c[:, :1])
                if H > 1
                else None
            )
            info.interior_point += isinstance(one, Answer)
            if one is not None and _solved(one):
                u = np.clip(one.x[:n], -self.u_max, self.u_max)
                status = f"one-step ({status})"
                info.active = [0] if np.any(~far[:, 0] & (g[:, 0] @ u - rhs[:, 0] < 1e-4)) else []
            else:
                u = self._fallback(phi[near, 0], g[near, 0], rho[near])
                status = f"fallback ({status})"
        solve_s = time.perf_counter() - t1
        phi_now = float(phi[near, 0]) if lead0.size else self.max_distance  # every term beyond the truncation
        info.status, info.solve_s, info.query_s, info.phi, info.rho = (
            status,
            solve_s,
            query_s,
            phi_now,
            float(rho[near]),
        )
        info.index, info.cloud = int(terms.index[near, 0]), near - 1
        info.steps += 1
        info.lookahead_s = lookahead_s
        return u

    def _tau_other(self, rho: np.ndarray) -> np.ndarray:
        """Per term, the truncation it is asked with where it does not lead: beyond ``gamma + dt |u_max| +
        (anticipation + dt) rho + OTHER_ABOVE`` its k = 0 row, ``g^T u >= (gamma + rho A - phi) / dt + rho``
        with ``|g| = 1``, cannot bind at any velocity within the limits; never above ``max_distance``."""
        reach = self.gamma + self.dt * float(np.linalg.norm(self.u_max)) + OTHER_ABOVE
        return np.minimum(reach + (self.anticipation + self.dt) * rho, self.max_distance)

    def _qp_for(self, terms: int, horizon: int | None = None) -> SparseQP:
        """The QP for this many barrier terms and ``horizon`` (default the controller's), built once (its
        OSQP factorisation kept) per pair."""
        H = self.H if horizon is None else horizon
        qp = self._qps.get((H, terms))
        if qp is None:
            # the proximal term keeps the horizon's plan near the last one; H = 1 has no plan beyond the step
            # taken, and the one-step QP that answers when the plan failed has none to stay near
            prox = self.proximal if H == self.H > 1 else 0.0
            qp = self._qps[(H, terms)] = SparseQP(
                self.n,
                H,
                self.dt,
                self.Q,
                self.R,
                self.u_max,
                self._lower,
                self._upper,
                terms,
                prox,
                self.slack_price,
                self.max_iter,
                self.stall_solver,
            )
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
