"""The MPC's quadratic program, built once per (robot, horizon) and updated in place every step: OSQP
keeps its factorisation's structure and warm-starts from the last solution.

Sparse (not condensed) form: variables ``z = [u_0 .. u_{H-1}, x_1 .. x_H, s]``; the dynamics
``x_{k+1} = x_k + dt u_k`` as equality rows (``x_0 = q``, the measured state), so every row touches a
few variables and the KKT system stays banded (a condensed form fills ``H^2 n^2 / 2`` entries: at H = 100
its solve took ~70 ms on the Panda). Rows: the dynamics; ``u`` within ``+-u_max``; ``x_k`` within the
joint limits; per barrier term ``t`` (the self term, each cloud: control/mpc.py) one safety row per
k = 0..H-1, ``g_tk^T u_k + c_tk g_tk^T x_k + s_tk >= b_tk`` (a barrier between x_k and x_{k+1} divided
by dt, ``phi_t(x_k)`` expanded about the prediction, ``c`` its gain: control/mpc.py; ``x_0`` is the
constant q, so row k = 0 is ``g_t0^T u_0 >= b_t0``), whose sparsity is fixed and values change.
Every such row has a slack ``s_tk >= 0`` priced at ``SLACK_WEIGHT``; one more row, without slack,
repeats the k = 0 row of the term named ``hard`` at a call (the controller names the term nearest
now), so a prediction, or a second term, that cannot be met does not make the step infeasible.
(Holding a slack at 0 by its bounds instead left OSQP at its iteration limit where a soft row could
not be met: the fixed slack is an equality its setup did not know.) ``slack_price`` (per rad/s; default
None: the quadratic price alone) prices the slacks linearly instead, an exact penalty (a row that
can be met is met exactly while its multiplier stays below the price), with a small curvature
``LINEAR_SLACK_CURVATURE``: measured, not the default (docs/control.md, "Options measured and left
off"). ``proximal`` (default 0) adds ``(proximal / 2) |u - warm|^2`` to the cost: the controller's
last plan, shifted, where its rows were linearised (control/mpc.py).

``stall_solver="clarabel"`` (default None: off): where both OSQP solves stop short, the same QP is handed
to Clarabel, an interior-point solver (``interior_point_solve``), which does not stall where ADMM does: a
horizon QP whose soft rows cannot all be met has multipliers of ~``SLACK_WEIGHT`` and ADMM converges
slowly there, while an interior-point method's iteration count hardly depends on them. Measured, opt-in
(the ``ipm`` extra): the exact horizon optimum cornered planar2 runs that the stalls' one-step answers
kept free (docs/control.md, "Options measured and left off").
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

SLACK_WEIGHT = 1e4  # per (rad/s)^2 of violated prediction row: far above the tracking cost
LINEAR_SLACK_CURVATURE = 1e-2  # with a linear slack_price: keeps the slacks' block strictly convex
MAX_ITER = 4000  # OSQP iterations a solve may take (SafeMPC max_iter; docs/control.md, "Options measured and left off")
SCALING = 10  # OSQP's equilibration passes for the first solve (OSQP's default); the rescue solve has none
STALL_SOLVERS = ("clarabel",)  # SafeMPC stall_solver: what answers a QP where OSQP stopped short
TIMED_OUT = "timed out"  # the status of a solve not started: its time limit had passed
MIN_SOLVE_S = 5e-5  # s: a solve with less time left than this is not started
NO_LIMIT = 1e10  # s: OSQP's own default time limit (none)


@dataclass(frozen=True)
class Status:
    """OSQP's ``info`` as far as the controller reads it."""

    status: str


@dataclass(frozen=True)
class Answer:
    """A solve's answer in OSQP's shape (``x``, ``info.status``), from the interior-point solver: ``solve``
    returns one only where that solver answered (SafeMPC counts them)."""

    x: np.ndarray | None
    info: Status


class SparseQP:
    def __init__(
        self,
        n: int,
        H: int,
        dt: float,
        Q: np.ndarray,
        R: np.ndarray,
        u_max: np.ndarray,
        lower: np.ndarray,
        upper: np.ndarray,
        terms: int = 1,
        proximal: float = 0.0,
        slack_price: float | None = None,
        max_iter: int = MAX_ITER,
        stall_solver: str | None = None,
    ) -> None:
        self.n, self.H, self.dt, self.T, self.proximal, self.max_iter = n, H, dt, terms, float(proximal), int(max_iter)
        self.stall_solver = stall_solver
        self.slack_price = None if slack_price is None else float(slack_price)
        N = n * H
        M = terms * H  # safety rows and their slacks, term-major: row t * H + k; then the hard row
        self.N, self.M = N, M
        iu, ix, isl = 0, N, 2 * N  # offsets of u, x, s in z
        self.nz = 2 * N + M
        I = sp.identity
        # the proximal term (proximal / 2) |u - warm|^2 adds to the inputs' block (its linear part: solve)
        self.P = sp.triu(
            sp.block_diag(
                [sp.kron(I(H), R) + self.proximal * I(N), sp.kron(I(H), Q), self._slack_curvature() * I(M)],
                format="csc",
            ),
            format="csc",
        )
        self.Qb = sp.kron(I(H), Q, format="csr")
        # dynamics: x_{k+1} - x_k - dt u_k = 0 (k >= 1), x_1 - dt u_0 = q
        Dx = sp.identity(N) - sp.kron(sp.eye(H, k=-1), I(n))
        dyn = sp.hstack([-dt * sp.identity(N), Dx, sp.csc_matrix((N, M))])
        box = sp.hstack([sp.identity(2 * N), sp.csc_matrix((2 * N, M))])  # u box and x box
        # safety pattern: row (t, k) has g_tk on u_k and (k >= 1) on x_k, and its slack
        k = np.repeat(np.arange(H), n)
        j = np.tile(np.arange(n), H)
        r_u, c_u = k, iu + k * n + j
        r_x, c_x = k[k >= 1], ix + (k[k >= 1] - 1) * n + j[k >= 1]  # x_k is the (k-1)-th x block
        one = np.concatenate([r_u, r_x, np.arange(H)]), np.concatenate([c_u, c_x, np.full(H, -1)])
        rows = np.concatenate([one[0] + t * H for t in range(terms)])
        cols = np.concatenate([np.where(one[1] < 0, isl + t * H + one[0], one[1]) for t in range(terms)])
        self._rows, self._cols = rows, cols
        rows = np.concatenate([rows, np.full(n, M)])  # the hard row: g on u_0
        cols = np.concatenate([cols, iu + np.arange(n)])
        safe = sp.csc_matrix((np.ones(len(rows)), (rows, cols)), shape=(M + 1, self.nz))
        slack = sp.hstack([sp.csc_matrix((M, 2 * N)), sp.identity(M)])
        A = sp.vstack([dyn, box, safe, slack], format="csc")
        A.sort_indices()
        coo_c = np.repeat(np.arange(A.shape[1]), np.diff(A.indptr))
        key = {(int(rr), int(cc)): i for i, (rr, cc) in enumerate(zip(A.indices, coo_c))}
        base = 3 * N
        slots = np.array([key[(base + int(rr), int(cc))] for rr, cc in zip(rows, cols)], dtype=np.int64)
        self._slots, self._hard_slots = slots[:-n], slots[-n:]
        rows, cols = self._rows, self._cols
        self._is_slack = cols >= isl
        self._is_x = (cols >= ix) & (cols < isl)
        self._g_index = np.where(self._is_slack, 0, (cols % N) % n)  # the joint an entry multiplies
        self.Ax = A.data.copy()
        inf = np.inf
        self.l = np.concatenate([np.zeros(N), np.tile(-u_max, H), np.tile(lower, H), np.full(M + 1, -inf), np.zeros(M)])
        self.u = np.concatenate(
            [np.zeros(N), np.tile(u_max, H), np.tile(upper, H), np.full(M + 1, inf), np.full(M, inf)]
        )
        self.A = A
        self.solver = self._setup(SCALING)
        self._rescue = None  # set up at the first solve that needs it

    def _slack_curvature(self) -> float:
        return SLACK_WEIGHT if self.slack_price is None else LINEAR_SLACK_CURVATURE

    def _setup(self, scaling: int):
        import osqp

        solver = osqp.OSQP()
        solver.setup(
            P=self.P,
            q=np.zeros(self.nz),
            A=self.A,
            l=self.l,
            u=self.u,
            warm_starting=True,
            verbose=False,
            polishing=False,
            eps_abs=1e-5,
            eps_rel=1e-5,
            max_iter=self.max_iter,
            scaling=scaling,
        )
        return solver

    def solve(
        self,
        q: np.ndarray,
        ref: np.ndarray,
        g: np.ndarray,
        rhs: np.ndarray,
        warm: np.ndarray | None,
        hard: int | None = 0,
        x_scale: np.ndarray | None = None,
        until: float | None = None,
    ):
        """``q (n,)`` the state now, ``ref (H, n)`` the reference of x_1..x_H, safety rows ``g (T, H, n)``
        (or ``(H, n)`` for one term) with lower bounds ``rhs (T, H)`` (in terms of ``g_tk^T u_k + c_tk
        g_tk^T x_k``, ``c = x_scale (T, H)``, default 1; -inf: inactive); ``hard``: the term whose k = 0 row
        is also imposed without slack (None: none); ``warm (H * n,)`` the inputs OSQP starts from and, where
        the QP has a ``proximal`` weight, the inputs the cost keeps the answer near (None: zeros). Returns
        OSQP's result; ``x[:H * n]`` are the inputs. ``until`` (``time.perf_counter()`` seconds; None: no
        limit): every solve stops by then (OSQP's ``time_limit``; its status then says so and the caller
        falls back), and a solve that would start later is not started (status ``TIMED_OUT``)."""
        N, n, H, M = self.N, self.n, self.H, self.M
        g = np.asarray(g, np.float64).reshape(self.T, H, n)
        lin = np.zeros(self.nz)
        lin[N : 2 * N] = -(self.Qb @ ref.ravel())
        if self.slack_price is not None:
            lin[2 * N :] = self.slack_price
        if self.proximal and warm is not None:
            lin[:N] = -self.proximal * np.asarray(warm, np.float64)
        flat = g.reshape(M, n)
        vals = flat[self._rows, self._g_index]
        vals[self._is_slack] = 1.0
        if x_scale is not None:
            vals[self._is_x] *= np.asarray(x_scale, np.float64).ravel()[self._rows[self._is_x]]
        self.Ax[self._slots] = vals
        rhs = np.asarray(rhs, np.float64).reshape(self.T, H)
        self.Ax[self._hard_slots] = g[0 if hard is None else hard, 0]
        self.l[:n] = q  # x_1 - dt u_0 = q
        self.u[:n] = q
        self.l[3 * N : 3 * N + M] = rhs.ravel()
        self.l[3 * N + M] = -np.inf if hard is None else rhs[hard, 0]
        z0 = None
        if warm is not None:
            z0 = np.concatenate([warm, (q + self.dt * np.cumsum(warm.reshape(H, n), axis=0)).ravel(), np.zeros(M)])
        res = self._run(self.solver, lin, z0, until)
        if solved(res) or _timed_out(res):
            return res
        # where a soft row cannot be met beside the hard one its multiplier is ~SLACK_WEIGHT, and the
        # equilibrated solver can stall at its iteration limit with the hard row unmet (4 000 iterations on
        # tests/control/test_mpc.py's conflict; unscaled: 175); unscaled, long horizons stall more often
        # (planar2 H = 50: 215 fallbacks in 30 runs where the scaled solver had 5). So: scaled first, then
        # unscaled
        if self._rescue is None:
            self._rescue = self._setup(0)
        rescue = self._run(self._rescue, lin, z0, until)
        if solved(rescue) or _timed_out(rescue):
            return rescue
        if self.stall_solver is None:
            return res
        ip = interior_point_solve(self.P, lin, self._current_A(), self.l, self.u)
        return res if ip.x is None else ip

    def _current_A(self) -> sp.csc_matrix:
        """The constraint matrix with this step's values (OSQP holds its own copy)."""
        return sp.csc_matrix((self.Ax, self.A.indices, self.A.indptr), shape=self.A.shape)

    def _run(self, solver, lin: np.ndarray, z0: np.ndarray | None, until: float | None):
        left = NO_LIMIT
        if until is not None:
            left = until - time.perf_counter()
            if left <= MIN_SOLVE_S:
                return Answer(None, Status(TIMED_OUT))
        solver.update_settings(time_limit=left)
        solver.update(q=lin, l=self.l, u=self.u, Ax=self.Ax)
        if z0 is not None:
            solver.warm_start(x=z0)
        return solver.solve(raise_error=False)


def _timed_out(res) -> bool:
    """The solve stopped at (or never started before) its time limit."""
    status = str(res.info.status).lower()
    return status == TIMED_OUT or "time limit" in status


def solved(res) -> bool:
    """OSQP's (or ``Answer``'s) status says solved."""
    return str(res.info.status).lower() == "solved"


def interior_point_solve(P: sp.csc_matrix, q: np.ndarray, A: sp.csc_matrix, l: np.ndarray, u: np.ndarray) -> Answer:
    """``min z^T P z / 2 + q^T z`` s.t. ``l <= A z <= u`` (OSQP's form; ``P`` upper triangular) by Clarabel:
    equal bounds become its zero cone, finite one-sided bounds its nonnegative cone (``b - A' z >= 0``),
    infinite ones are dropped. ``x`` is None unless Clarabel reports the problem solved."""
    import clarabel

    eq = np.isfinite(l) & np.isfinite(u) & (u - l <= 1e-12)
    lo, up = np.isfinite(l) & ~eq, np.isfinite(u) & ~eq
    A = sp.csr_matrix(A)
    rows = sp.vstack([A[eq], -A[lo], A[up]], format="csc")
    b = np.concatenate([l[eq], -l[lo], u[up]])
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    cones = [clarabel.ZeroConeT(int(eq.sum())), clarabel.NonnegativeConeT(int(lo.sum() + up.sum()))]
    sol = clarabel.DefaultSolver(sp.csc_matrix(P), np.asarray(q, np.float64), rows, b, cones, settings).solve()
    ok = str(sol.status) == "Solved"
    x = np.asarray(sol.x, np.float64) if ok else None
    if x is not None and not np.all(np.isfinite(x)):
        x, ok = None, False
    return Answer(x, Status("solved" if ok else f"interior point: {sol.status}"))
