"""The MPC's quadratic program, built once per (robot, horizon) and updated in place every step: OSQP
keeps its factorisation's structure and warm-starts from the last solution.

Sparse (not condensed) form: variables ``z = [u_0 .. u_{H-1}, x_1 .. x_H, s_1 .. s_{H-1}]``; the dynamics
``x_{k+1} = x_k + dt u_k`` as equality rows (``x_0 = q``, the measured state), so every row touches a
few variables and the KKT system stays banded (a condensed form fills ``H^2 n^2 / 2`` entries: at H = 100
its solve took ~70 ms on the Panda). Rows: the dynamics; ``u`` within ``+-u_max``; ``x_k`` within the
joint limits; one safety row per k = 0..H-1, ``g_k^T u_k + g_k^T x_k >= b_k`` (the barrier between x_k
and x_{k+1} divided by dt, ``phi(x_k)`` expanded about the prediction; ``x_0`` is the constant q, so row 0
is ``g_0^T u_0 >= b_0``), whose sparsity is fixed and values change; slacks ``s_k >= 0`` on rows
k >= 1, priced at ``SLACK_WEIGHT``: row 0 (at the measured state) is hard, a prediction that cannot be
met does not make the step infeasible.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

SLACK_WEIGHT = 1e4  # per (rad/s)^2 of violated prediction row: far above the tracking cost


class SparseQP:
    def __init__(self, n: int, H: int, dt: float, Q: np.ndarray, R: np.ndarray, u_max: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> None:
        import osqp

        self.n, self.H, self.dt = n, H, dt
        N = n * H
        M = H - 1
        self.N, self.M = N, M
        iu, ix, isl = 0, N, 2 * N  # offsets of u, x, s in z
        self.nz = 2 * N + M
        I = sp.identity
        P = sp.block_diag([sp.kron(I(H), R), sp.kron(I(H), Q), SLACK_WEIGHT * I(M)] if M else [sp.kron(I(H), R), sp.kron(I(H), Q)], format="csc")
        self.P = sp.triu(P, format="csc")
        self.Qb = sp.kron(I(H), Q, format="csr")
        # dynamics: x_{k+1} - x_k - dt u_k = 0 (k >= 1), x_1 - dt u_0 = q
        Dx = sp.identity(N) - sp.kron(sp.eye(H, k=-1), I(n))
        dyn = sp.hstack([-dt * sp.identity(N), Dx, sp.csc_matrix((N, M))])
        box = sp.hstack([sp.identity(2 * N), sp.csc_matrix((2 * N, M))])  # u box and x box
        # safety pattern: row k has g_k on u_k and (k >= 1) on x_k, and its slack
        r, c = [], []
        for k in range(H):
            r += [k] * n
            c += list(range(iu + k * n, iu + (k + 1) * n))
            if k >= 1:
                r += [k] * n
                c += list(range(ix + (k - 1) * n, ix + k * n))  # x_k is the (k-1)-th x block
                r.append(k)
                c.append(isl + k - 1)
        self._rows, self._cols = np.array(r), np.array(c)
        safe = sp.csc_matrix((np.ones(len(r)), (r, c)), shape=(H, self.nz))
        slack = sp.hstack([sp.csc_matrix((M, 2 * N)), sp.identity(M)])
        A = sp.vstack([dyn, box, safe, slack], format="csc")
        A.sort_indices()
        coo_c = np.repeat(np.arange(A.shape[1]), np.diff(A.indptr))
        key = {(int(rr), int(cc)): i for i, (rr, cc) in enumerate(zip(A.indices, coo_c))}
        base = 3 * N
        self._slots = np.array([key[(base + int(rr), int(cc))] for rr, cc in zip(self._rows, self._cols)], dtype=np.int64)
        self._is_slack = self._cols >= isl
        self._g_index = np.where(self._is_slack, 0, (self._cols % N) % n)  # the joint an entry multiplies
        self.Ax = A.data.copy()
        inf = np.inf
        self.l = np.concatenate([np.zeros(N), np.tile(-u_max, H), np.tile(lower, H), np.full(H, -inf), np.zeros(M)])
        self.u = np.concatenate([np.zeros(N), np.tile(u_max, H), np.tile(upper, H), np.full(H, inf), np.full(M, inf)])
        self.solver = osqp.OSQP()
        self.solver.setup(P=self.P, q=np.zeros(self.nz), A=A, l=self.l, u=self.u, warm_starting=True, verbose=False,
                          polishing=False, eps_abs=1e-5, eps_rel=1e-5, max_iter=4000)

    def solve(self, q: np.ndarray, ref: np.ndarray, g: np.ndarray, rhs: np.ndarray, warm: np.ndarray | None):
        """``q (n,)`` the state now, ``ref (H, n)`` the reference of x_1..x_H, safety rows ``g (H, n)`` with
        lower bounds ``rhs (H,)`` (in terms of ``g_k^T u_k + g_k^T x_k``). Returns OSQP's result;
        ``x[:H * n]`` are the inputs."""
        N, n, H = self.N, self.n, self.H
        lin = np.zeros(self.nz)
        lin[N : 2 * N] = -(self.Qb @ ref.ravel())
        vals = g[self._rows, self._g_index]
        vals[self._is_slack] = 1.0
        self.Ax[self._slots] = vals
        self.l[:n] = q  # x_1 - dt u_0 = q
        self.u[:n] = q
        self.l[3 * N : 3 * N + H] = rhs
        self.solver.update(q=lin, l=self.l, u=self.u, Ax=self.Ax)
        if warm is not None:
            u = warm.reshape(H, n)
            x = q + self.dt * np.cumsum(u, axis=0)
            self.solver.warm_start(x=np.concatenate([warm, x.ravel(), np.zeros(self.M)]))
        return self.solver.solve(raise_error=False)
