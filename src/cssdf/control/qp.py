"""The MPC's quadratic program in condensed form (inputs only), built once per (robot, horizon) and
updated in place every step: OSQP keeps its factorisation's structure and warm-starts from the last
solution.

Variables ``u = [u_0 .. u_{H-1}]`` (H * n), states ``x_k = q + dt * sum_{j<k} u_j`` (``x_k = q + dt S_k u``).
Rows: ``u`` within ``+-u_max``; ``x_k`` within the joint limits (k = 1..H); one safety row per k = 0..H-1,
whose sparsity is fixed (row k touches u_0 .. u_k; only its values change). Row 0 (at the measured state)
is hard; rows k >= 1 (at predicted states, linearised about a guess) each have a slack ``s_k >= 0`` priced
at ``SLACK_WEIGHT``: a prediction that cannot be met does not make the step infeasible.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp


SLACK_WEIGHT = 1e4  # per (rad/s)^2 of violated prediction row: far above the tracking cost


class CondensedQP:
    def __init__(self, n: int, H: int, dt: float, Q: np.ndarray, R: np.ndarray, u_max: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> None:
        import osqp

        self.n, self.H, self.dt = n, H, dt
        self.u_max, self.lower, self.upper = u_max, lower, upper
        N = n * H
        self.N, self.M = N, H - 1  # inputs, slacks (one per predicted row k >= 1)
        L = np.tril(np.ones((H, H)))  # x_{k+1} sums u_0..u_k
        self.Sx = dt * np.kron(L, np.eye(n))  # (N, N): rows of x_1..x_H
        self.Qb = np.kron(np.eye(H), Q)
        P = np.zeros((N + self.M, N + self.M))
        P[:N, :N] = self.Sx.T @ self.Qb @ self.Sx + np.kron(np.eye(H), R)
        P[N:, N:] = SLACK_WEIGHT * np.eye(self.M)
        self.P = sp.csc_matrix(np.triu(P))
        # rows: u bounds (N), x_1..x_H within the limits (N), safety rows (H; row k >= 1 has its slack), slacks >= 0 (M)
        mask = np.kron(np.tril(np.ones((H, H))), np.ones((1, n)))
        self._rows, self._cols = np.nonzero(mask)
        A_safe = sp.hstack([sp.csc_matrix((np.ones(len(self._rows)), (self._rows, self._cols)), shape=(H, N)),
                            sp.vstack([sp.csc_matrix((1, self.M)), sp.identity(self.M)]) if self.M else sp.csc_matrix((H, 0))])
        zN = sp.csc_matrix((N, self.M))
        A = sp.vstack([sp.hstack([sp.identity(N), zN]), sp.hstack([sp.csc_matrix(self.Sx), zN]), A_safe,
                       sp.hstack([sp.csc_matrix((self.M, N)), sp.identity(self.M)])], format="csc")
        A.sort_indices()
        coo_r, coo_c = self._csc_coordinates(A)
        key = {(r, c): i for i, (r, c) in enumerate(zip(coo_r, coo_c))}
        self._slots = np.array([key[(2 * N + r, c)] for r, c in zip(self._rows, self._cols)], dtype=np.int64)
        self.Ax = A.data.copy()
        inf = np.inf
        self.l = np.concatenate([np.tile(-u_max, H), np.zeros(N), np.full(H, -inf), np.zeros(self.M)])
        self.u = np.concatenate([np.tile(u_max, H), np.zeros(N), np.full(H, inf), np.full(self.M, inf)])
        self.solver = osqp.OSQP()
        self.solver.setup(P=self.P, q=np.zeros(N + self.M), A=A, l=self.l, u=self.u, warm_starting=True, verbose=False,
                          polishing=False, eps_abs=1e-5, eps_rel=1e-5, max_iter=4000)

    @staticmethod
    def _csc_coordinates(A: sp.csc_matrix) -> tuple[np.ndarray, np.ndarray]:
        cols = np.repeat(np.arange(A.shape[1]), np.diff(A.indptr))
        return A.indices.copy(), cols

    def safety_values(self, g: np.ndarray) -> np.ndarray:
        """Row k of ``g_k^T u_k + dt g_k^T S_k u`` (the linearised barrier between x_k and x_{k+1}):
        ``g (H, n)`` -> the values of the pattern's entries, in ``(rows, cols)`` order."""
        n, dt = self.n, self.dt
        block = self._cols // n  # which u_j an entry multiplies
        j = self._cols % n
        k = self._rows
        # d/du_j: g_k for j = k (x_{k+1} - x_k = dt u_k, divided by dt), dt g_k for j < k (through x_k)
        return np.where(block == k, 1.0, dt) * g[k, j]

    def solve(self, q: np.ndarray, ref: np.ndarray, g: np.ndarray, rhs: np.ndarray, warm: np.ndarray | None):
        """``q (n,)`` the state now, ``ref (H, n)`` the reference of x_1..x_H, safety rows ``g (H, n)`` with
        lower bounds ``rhs (H,)`` (row 0 hard, rows k >= 1 softened by their slack). Returns OSQP's
        result; ``x[:H * n]`` are the inputs."""
        N = self.N
        lin = np.concatenate([self.Sx.T @ self.Qb @ (np.tile(q, self.H) - ref.ravel()), np.zeros(self.M)])
        self.Ax[self._slots] = self.safety_values(g)
        self.l[N : 2 * N] = np.tile(self.lower - q, self.H)
        self.u[N : 2 * N] = np.tile(self.upper - q, self.H)
        self.l[2 * N : 2 * N + self.H] = rhs
        self.solver.update(q=lin, l=self.l, u=self.u, Ax=self.Ax)
        if warm is not None:
            self.solver.warm_start(x=np.concatenate([warm, np.zeros(self.M)]))
        return self.solver.solve(raise_error=False)
