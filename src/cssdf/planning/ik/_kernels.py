"""Compiled inverse kinematics of one frame (numba, float64): Levenberg-Marquardt from many seeds.

Per seed: the frame's pose error ``e = (p* - p, w log(R* R^T))`` (position in m, rotation as the
world-frame rotation vector scaled by ``w``, 0 for a position-only target), the frame's geometric Jacobian
``Jac (6, dof)`` (its rotation rows scaled by ``w``), and the step ``dq = (Jac^T Jac + lambda I)^-1
Jac^T e`` with ``lambda = |e|^2 + LAMBDA0`` (Sugihara's damping: Gauss-Newton near a solution, gradient
descent far from one), at most ``MAX_STEP`` rad a joint, clamped into the joint limits. A seed stops when
the errors are within tolerance, when ``STALL`` steps in a row have not lowered ``|e|^2`` by a part in
1e3, or after ``max_iter`` steps. Solving stops after ``want`` seeds have converged.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ...robots._fk_kernels import fk_of

LAMBDA0 = 1e-9
MAX_STEP = 0.4  # rad (or m) a joint a step
STALL = 12


@njit(cache=True, inline="always")
def _frame(R, t, body, F, Rf, pf):  # pragma: no cover
    """The frame's rotation ``Rf (3, 3)`` and position ``pf (3,)`` from the joint frames."""
    if body < 0:
        for a in range(3):
            for b in range(3):
                Rf[a, b] = F[a, b]
            pf[a] = F[a, 3]
        return
    for a in range(3):
        for b in range(3):
            Rf[a, b] = R[body, a, 0] * F[0, b] + R[body, a, 1] * F[1, b] + R[body, a, 2] * F[2, b]
        pf[a] = R[body, a, 0] * F[0, 3] + R[body, a, 1] * F[1, 3] + R[body, a, 2] * F[2, 3] + t[body, a]


@njit(cache=True, inline="always")
def _rotation_error(Rg, Rf, out):  # pragma: no cover
    """``out (3,)``: the rotation vector of ``Rg Rf^T`` (world frame); returns its angle."""
    E = np.empty((3, 3))
    for a in range(3):
        for b in range(3):
            E[a, b] = Rg[a, 0] * Rf[b, 0] + Rg[a, 1] * Rf[b, 1] + Rg[a, 2] * Rf[b, 2]
    c = 0.5 * (E[0, 0] + E[1, 1] + E[2, 2] - 1.0)
    c = min(1.0, max(-1.0, c))
    angle = np.arccos(c)
    vx, vy, vz = E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]  # 2 sin(angle) * axis
    s = np.sqrt(vx * vx + vy * vy + vz * vz)
    if angle < 1e-6:
        out[0], out[1], out[2] = 0.5 * vx, 0.5 * vy, 0.5 * vz
    elif np.pi - angle > 1e-4:
        k = angle / s
        out[0], out[1], out[2] = k * vx, k * vy, k * vz
    else:  # near pi: the axis from the symmetric part c I + (1 - c) a a^T, its sign from the skew part
        best = 0
        for a in range(1, 3):
            if E[a, a] > E[best, best]:
                best = a
        col = np.empty(3)  # column `best` of (1 - c) a a^T: proportional to a
        for a in range(3):
            col[a] = 0.5 * (E[a, best] + E[best, a])
        col[best] = E[best, best] - c
        n = np.sqrt(col[0] ** 2 + col[1] ** 2 + col[2] ** 2)
        sign = 1.0 if col[0] * vx + col[1] * vy + col[2] * vz >= 0 else -1.0
        for a in range(3):
            out[a] = sign * angle * col[a] / n
    return angle


@njit(cache=True)
def frame_jacobian(q, kin, body, F, rot_weight, Jac, pose):  # pragma: no cover
    """``Jac (6, dof)``: the frame's geometric Jacobian (rows 3-5 scaled by ``rot_weight``) at ``q``;
    ``pose (4, 4)`` the frame's pose."""
    J = q.shape[0]
    R = np.empty((J, 3, 3))
    t = np.empty((J, 3))
    fk_of(q, kin, R, t)
    Rf = np.empty((3, 3))
    pf = np.empty(3)
    _frame(R, t, body, F, Rf, pf)
    _columns(R, t, kin, body, pf, rot_weight, Jac)
    for a in range(3):
        for b in range(3):
            pose[a, b] = Rf[a, b]
        pose[a, 3] = pf[a]
        pose[3, a] = 0.0
    pose[3, 3] = 1.0


@njit(cache=True, inline="always")
def _columns(R, t, kin, body, pf, rot_weight, Jac):  # pragma: no cover
    J = Jac.shape[1]
    for j in range(J):
        for a in range(6):
            Jac[a, j] = 0.0
        if body < 0 or not kin.ancestors[body, j]:
            continue
        ax = np.empty(3)
        for a in range(3):
            ax[a] = R[j, a, 0] * kin.axis[j, 0] + R[j, a, 1] * kin.axis[j, 1] + R[j, a, 2] * kin.axis[j, 2]
        if kin.revolute[j]:
            l0, l1, l2 = pf[0] - t[j, 0], pf[1] - t[j, 1], pf[2] - t[j, 2]
            Jac[0, j] = ax[1] * l2 - ax[2] * l1
            Jac[1, j] = ax[2] * l0 - ax[0] * l2
            Jac[2, j] = ax[0] * l1 - ax[1] * l0
            for a in range(3):
                Jac[3 + a, j] = rot_weight * ax[a]
        else:
            for a in range(3):
                Jac[a, j] = ax[a]


@njit(cache=True, inline="always")
def _solve_spd(A, b, x):  # pragma: no cover
    """``x = A^-1 b`` for a symmetric positive definite ``A (n, n)`` (Cholesky, in place on A)."""
    n = A.shape[0]
    for j in range(n):
        s = A[j, j]
        for k in range(j):
            s -= A[j, k] * A[j, k]
        A[j, j] = np.sqrt(max(s, 1e-300))
        for i in range(j + 1, n):
            s = A[i, j]
            for k in range(j):
                s -= A[i, k] * A[j, k]
            A[i, j] = s / A[j, j]
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= A[i, k] * x[k]
        x[i] = s / A[i, i]
    for i in range(n - 1, -1, -1):
        s = x[i]
        for k in range(i + 1, n):
            s -= A[k, i] * x[k]
        x[i] = s / A[i, i]


@njit(cache=True)
def solve_seeds(
    seeds, kin, body, F, Rg, pg, rot_weight, lower, upper, max_iter, pos_tol, rot_tol, want, q_out, err_out, it_out
):  # pragma: no cover
    """``seeds (M, dof)`` -> per seed ``q_out (M, dof)`` (where it stopped), ``err_out (M, 2)`` (position
    error m, rotation error rad; rotation 0 when ``rot_weight == 0``), ``it_out (M,)`` steps taken (-1:
    not run). Returns how many seeds were run (module doc: it stops after ``want`` converged)."""
    M, J = seeds.shape
    R = np.empty((J, 3, 3))
    t = np.empty((J, 3))
    Rf = np.empty((3, 3))
    pf = np.empty(3)
    e = np.empty(6)
    er = np.empty(3)
    Jac = np.empty((6, J))
    A = np.empty((J, J))
    g = np.empty(J)
    dq = np.empty(J)
    q = np.empty(J)
    for m in range(M):
        it_out[m] = -1
    found = 0
    for m in range(M):
        for j in range(J):
            q[j] = min(upper[j], max(lower[j], seeds[m, j]))
        best = np.inf
        stall = 0
        it = 0
        perr, rerr = np.inf, np.inf
        while True:
            fk_of(q, kin, R, t)
            _frame(R, t, body, F, Rf, pf)
            for a in range(3):
                e[a] = pg[a] - pf[a]
            perr = np.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
            if rot_weight > 0:
                rerr = _rotation_error(Rg, Rf, er)
                for a in range(3):
                    e[3 + a] = rot_weight * er[a]
            else:
                rerr = 0.0
                e[3], e[4], e[5] = 0.0, 0.0, 0.0
            if (perr <= pos_tol and rerr <= rot_tol) or it >= max_iter:
                break
            cost = 0.0
            for a in range(6):
                cost += e[a] * e[a]
            if cost < best * (1.0 - 1e-3):
                best = cost
                stall = 0
            else:
                stall += 1
                if stall >= STALL:
                    break
            _columns(R, t, kin, body, pf, rot_weight, Jac)
            for i in range(J):
                s = 0.0
                for a in range(6):
                    s += Jac[a, i] * e[a]
                g[i] = s
                for k in range(i + 1):
                    s = 0.0
                    for a in range(6):
                        s += Jac[a, i] * Jac[a, k]
                    A[i, k] = s
                    A[k, i] = s
                A[i, i] += cost + LAMBDA0
            _solve_spd(A, g, dq)
            big = 0.0
            for j in range(J):
                big = max(big, abs(dq[j]))
            scale = MAX_STEP / big if big > MAX_STEP else 1.0
            for j in range(J):
                q[j] = min(upper[j], max(lower[j], q[j] + scale * dq[j]))
            it += 1
        for j in range(J):
            q_out[m, j] = q[j]
        err_out[m, 0] = perr
        err_out[m, 1] = rerr
        it_out[m] = it
        if perr <= pos_tol and rerr <= rot_tol:
            found += 1
            if found >= want:
                return m + 1
    return M
