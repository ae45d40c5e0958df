"""control/qp.py: the MPC's sparse QP against independent solutions of the same problem -- the rows it
builds against a dense matrix written from its docstring, its optimum against closed forms and against
SLSQP on the condensed problem (the inputs alone, x eliminated); the box limits hold, a hard row holds
without slack, a slack is non-zero only where a row binds and is the conflict's size where rows conflict,
and a QP updated in place answers as one built afresh."""

import numpy as np
import pytest

from cssdf.control.qp import SLACK_WEIGHT, SparseQP, interior_point_solve, solved

# OSQP stops at eps_abs = eps_rel = 1e-5 without polishing: on these problems its inputs are within 2.2e-4
# of the closed-form optimum (measured), so TOL = 5e-4
TOL = 5e-4
FEAS = 5e-5  # and its rows hold to its primal tolerance, eps_abs + eps_rel |A z| (~3e-5 here)
INF = np.inf


def _qp(n=2, H=3, dt=0.1, u_max=10.0, lower=-5.0, upper=5.0, terms=1, R=1e-6, **kw):
    return SparseQP(
        n, H, dt, np.eye(n), R * np.eye(n), np.full(n, u_max), np.full(n, lower), np.full(n, upper), terms, **kw
    )


def _dense_A(qp, g, x_scale=None, hard=0):
    """The constraint matrix as qp.py's docstring states it, written densely: dynamics, the u and x boxes,
    the safety rows (term-major, each with its slack), the hard row (term ``hard``'s k = 0 row on u_0,
    no slack), the slacks' own rows."""
    n, H, T, dt = qp.n, qp.H, qp.T, qp.dt
    N, M = n * H, T * H
    g = np.asarray(g, float).reshape(T, H, n)
    c = np.ones((T, H)) if x_scale is None else np.asarray(x_scale, float).reshape(T, H)
    A = np.zeros((N + 2 * N + M + 1 + M, 2 * N + M))
    for k in range(H):  # x_{k+1} - x_k - dt u_k = 0 (x_0 = q goes to the bounds)
        for j in range(n):
            A[k * n + j, k * n + j] = -dt
            A[k * n + j, N + k * n + j] = 1.0
            if k >= 1:
                A[k * n + j, N + (k - 1) * n + j] = -1.0
    A[N : 3 * N, : 2 * N] = np.eye(2 * N)
    for t in range(T):
        for k in range(H):
            r = 3 * N + t * H + k
            A[r, k * n : (k + 1) * n] = g[t, k]
            if k >= 1:
                A[r, N + (k - 1) * n : N + k * n] = c[t, k] * g[t, k]  # x_k is the (k-1)-th x block
            A[r, 2 * N + t * H + k] = 1.0
    A[3 * N + M, :n] = g[0 if hard is None else hard, 0]
    A[3 * N + M + 1 :, 2 * N :] = np.eye(M)
    return A


def _reference(n, H, dt, q, ref, g, rhs, hard, active, R=1e-6, x_scale=None, u_max=10.0, lower=-5.0, upper=5.0):
    """The same problem condensed (x_k = q + dt sum_{j<k} u_j eliminated) and solved in closed form:
    min sum_k |x_k - ref_k|^2 / 2 + u^T R u / 2 + SLACK_WEIGHT |s|^2 / 2 over (u, s) s.t. the finite rows
    ``g_tk^T u_k + c_tk g_tk^T x_k + s_tk >= rhs_tk`` (k >= 1 for the x term), the hard row
    ``g_h0^T u_0 >= rhs_h0``, ``s >= 0``. ``active`` names the constraints that hold with equality
    (("row", t, k), ("hard",), ("s", t, k)); the KKT system of those is solved, and the answer is
    certified optimal (a convex QP: KKT suffices): every constraint holds, every multiplier >= 0, the
    boxes are not reached. -> (u (H, n), s (T, H)); the slack of a row with rhs -inf is 0."""
    T = np.asarray(rhs).size // H
    g = np.asarray(g, float).reshape(T, H, n)
    rhs = np.asarray(rhs, float).reshape(T, H)
    c = np.ones((T, H)) if x_scale is None else np.asarray(x_scale, float).reshape(T, H)
    N = n * H
    L = dt * np.kron(np.tril(np.ones((H, H))), np.eye(n))  # x_1..x_H = q + L u
    qb = np.tile(q, H)
    finite = [(t, k) for t in range(T) for k in range(H) if np.isfinite(rhs[t, k])]
    F = len(finite)
    C, d, names = [], [], []
    for i, (t, k) in enumerate(finite):
        row = np.zeros(N + F)
        row[k * n : (k + 1) * n] = g[t, k]
        if k >= 1:  # c g^T x_k, x_k = q + (row block k-1 of L) u
            row[:N] += c[t, k] * g[t, k] @ L[(k - 1) * n : k * n]
        row[N + i] = 1.0
        C.append(row), d.append(rhs[t, k] - (c[t, k] * g[t, k] @ q if k >= 1 else 0.0)), names.append(("row", t, k))
        e = np.zeros(N + F)
        e[N + i] = 1.0
        C.append(e), d.append(0.0), names.append(("s", t, k))
    if hard is not None and np.isfinite(rhs[hard, 0]):
        row = np.zeros(N + F)
        row[:n] = g[hard, 0]
        C.append(row), d.append(rhs[hard, 0]), names.append(("hard",))
    C, d = np.array(C), np.array(d)
    assert set(active) <= set(names), set(active) - set(names)
    A = np.array([nm in active for nm in names])
    G = np.zeros((N + F, N + F))
    G[:N, :N] = L.T @ L + R * np.eye(N)
    G[N:, N:] = SLACK_WEIGHT * np.eye(F)
    h = np.r_[L.T @ (qb - np.asarray(ref, float).ravel()), np.zeros(F)]
    m = int(A.sum())
    K = np.block([[G, -C[A].T], [C[A], np.zeros((m, m))]])
    sol = np.linalg.solve(K, np.r_[-h, d[A]])
    v, lam = sol[: N + F], sol[N + F :]
    assert np.all(lam >= -1e-9), dict(zip([nm for nm, a in zip(names, A) if a], lam))  # a multiplier < 0: wrong set
    assert np.all(C @ v >= d - 1e-9), dict(zip(names, C @ v - d))  # a constraint left out is violated
    u, x = v[:N], qb + L @ v[:N]
    assert np.all(np.abs(u) < u_max) and np.all(x > lower) and np.all(x < upper)  # the boxes do not bind
    s = np.zeros((T, H))
    for i, (t, k) in enumerate(finite):
        s[t, k] = v[N + i]
    return u.reshape(H, n), s


def _answer(qp, res):
    assert solved(res), res.info.status
    N = qp.N
    return res.x[:N].reshape(qp.H, qp.n), res.x[N : 2 * N].reshape(qp.H, qp.n), res.x[2 * N :].reshape(qp.T, qp.H)


def test_rows_are_the_documented_matrix():
    """After a solve, the matrix OSQP was handed is the dense one written from the docstring, entry for entry
    (two terms, x_scale, the hard row on term 1), and the bounds hold q, the boxes and the rows' rhs."""
    n, H, dt = 2, 3, 0.1
    qp = _qp(n, H, dt, u_max=2.0, lower=-1.0, upper=1.5, terms=2)
    rng = np.random.default_rng(0)
    g, rhs, c = rng.normal(size=(2, H, n)), rng.normal(size=(2, H)), rng.uniform(1, 3, (2, H))
    q = np.array([0.2, -0.3])
    qp.solve(q, np.zeros((H, n)), g, rhs, None, hard=1, x_scale=c)
    assert np.array_equal(qp._current_A().toarray(), _dense_A(qp, g, c, hard=1))
    N, M = n * H, 2 * H
    assert np.array_equal(qp.l[:n], q) and np.array_equal(qp.u[:n], q) and not qp.l[n:N].any() and not qp.u[n:N].any()
    assert np.array_equal(qp.l[N : 3 * N], np.r_[np.full(N, -2.0), np.full(N, -1.0)])
    assert np.array_equal(qp.u[N : 3 * N], np.r_[np.full(N, 2.0), np.full(N, 1.5)])
    assert np.array_equal(qp.l[3 * N : 3 * N + M], rhs.ravel()) and qp.l[3 * N + M] == rhs[1, 0]
    assert np.all(qp.u[3 * N :] == INF) and np.array_equal(qp.l[3 * N + M + 1 :], np.zeros(M))


def test_free_tracking_is_the_least_squares_optimum():
    """No row binds: the answer is the unconstrained optimum, solved densely in closed form."""
    n, H, dt, R = 2, 4, 0.1, 1e-3
    qp = _qp(n, H, dt, R=R)
    q, goal = np.array([0.1, -0.1]), np.array([0.6, 0.4])
    u, x, s = _answer(qp, qp.solve(q, np.tile(goal, (H, 1)), np.zeros((H, n)), np.full(H, -INF), None))
    L = dt * np.kron(np.tril(np.ones((H, H))), np.eye(n))
    expect = np.linalg.solve(L.T @ L + R * np.eye(H * n), L.T @ np.tile(goal - q, H))
    assert np.abs(u.ravel() - expect).max() < TOL
    assert np.abs(x - (q + dt * np.cumsum(u, 0))).max() < 1e-5  # the dynamics rows
    assert np.abs(s).max() < 1e-6  # inactive rows: no slack


def test_box_limits_hold():
    """A goal beyond reach at the speed limit and beyond the upper joint limit: every input at +u_max until
    x reaches the limit, then x stays on it -- x_k = min(q + k dt u_max, upper), in closed form."""
    n, H, dt, u_max, upper = 2, 6, 0.1, 1.0, 0.25
    qp = _qp(n, H, dt, u_max=u_max, lower=-0.5, upper=upper)
    q = np.array([0.0, -0.1])
    u, x, _ = _answer(qp, qp.solve(q, np.tile([1.0, 1.0], (H, 1)), np.zeros((H, n)), np.full(H, -INF), None))
    k = np.arange(1, H + 1)[:, None]
    assert np.abs(x - np.minimum(q + k * dt * u_max, upper)).max() < TOL
    assert np.all(np.abs(u) <= u_max + FEAS) and np.all(x <= upper + FEAS) and np.all(x >= -0.5 - FEAS)
    assert np.abs(u[:2, 0] - u_max).max() < TOL and np.abs(u[:3, 1] - u_max).max() < TOL  # 0.25 / 0.1 = 2.5, 3.5 steps


def test_hard_row_holds_without_slack():
    """The row g^T u_0 >= 1 (g = e_1) against a reference that pulls the other way. Hard (and its soft
    copy): u_0 along g is 1 to OSQP's tolerance, no slack. Soft alone (hard=None): it gives way by its
    slack, multiplier / SLACK_WEIGHT (4e-6 here). Both the closed-form optimum."""
    n, H, dt = 2, 3, 0.1
    q, ref = np.zeros(n), np.tile([-0.3, 0.2], (H, 1))
    g = np.zeros((H, n))
    g[0] = [1.0, 0.0]
    rhs = np.full(H, -INF)
    rhs[0] = 1.0
    qp = _qp(n, H, dt)
    u, _, s = _answer(qp, qp.solve(q, ref, g, rhs, None, hard=0))
    u_ref, s_ref = _reference(n, H, dt, q, ref, g, rhs, 0, {("hard",), ("s", 0, 0)})
    assert u_ref[0, 0] == pytest.approx(1.0, abs=1e-12) and s_ref[0, 0] == pytest.approx(0.0, abs=1e-12)
    assert abs(u[0, 0] - 1.0) < FEAS and abs(s[0, 0]) < FEAS and np.abs(u - u_ref).max() < TOL
    soft, _, s_soft = _answer(qp, qp.solve(q, ref, g, rhs, None, hard=None))
    u_ref, s_ref = _reference(n, H, dt, q, ref, g, rhs, None, {("row", 0, 0)})
    assert s_ref[0, 0] == pytest.approx(4.0004e-6, rel=1e-4)  # the row gives way by multiplier / SLACK_WEIGHT
    assert np.abs(soft - u_ref).max() < TOL and abs(s_soft[0, 0] - s_ref[0, 0]) < 1e-8
    assert abs(soft[0, 0] + s_soft[0, 0] - 1.0) < FEAS  # met with its slack


def test_slack_only_where_rows_conflict():
    """Two terms, term 0's k = 0 row hard. Rows that hold at the tracking optimum: no slack. Rows that can
    be met together: met, the soft one giving way by multiplier / SLACK_WEIGHT only (3.5e-6). Rows that
    cannot (u_x >= 1 hard, -u_x >= 0.5 soft): the hard one holds, and the soft row's slack is the
    conflict, 1.5. Each against the closed-form optimum."""
    n, H, dt = 2, 3, 0.1
    qp = _qp(n, H, dt, terms=2)
    q, ref = np.zeros(n), np.tile([-0.3, -0.3], (H, 1))  # the reference pulls both joints down
    g = np.zeros((2, H, n))
    g[0, 0], g[1, 0] = [1.0, 0.0], [0.0, 1.0]
    rhs = np.full((2, H), -INF)
    rhs[:, 0] = [-10.0, -10.0]  # far below what tracking does (u_0 = -2.9997): inactive
    u, _, s = _answer(qp, qp.solve(q, ref, g, rhs, None, 0))
    u_ref, _ = _reference(n, H, dt, q, ref, g, rhs, 0, {("s", 0, 0), ("s", 1, 0)})
    assert (
        np.abs(s).max() < 1e-6
        and np.abs(u - u_ref).max() < TOL
        and u_ref[0] == pytest.approx([-2.9997, -2.9997], abs=1e-6)
    )
    rhs[:, 0] = [1.0, 0.5]  # both bind, compatible
    u, _, s = _answer(qp, qp.solve(q, ref, g, rhs, None, 0))
    u_ref, s_ref = _reference(n, H, dt, q, ref, g, rhs, 0, {("hard",), ("s", 0, 0), ("row", 1, 0)})
    assert s_ref[1, 0] == pytest.approx(3.5003e-6, rel=1e-4) and s_ref[0, 0] == 0
    assert np.abs(u - u_ref).max() < TOL and np.abs(s - s_ref).max() < FEAS
    g[1, 0] = [-1.0, 0.0]  # now u_x >= 1 (hard) and -u_x >= 0.5 (soft) cannot both hold
    u, _, s = _answer(qp, qp.solve(q, ref, g, rhs, None, 0))
    u_ref, s_ref = _reference(n, H, dt, q, ref, g, rhs, 0, {("hard",), ("s", 0, 0), ("row", 1, 0)})
    assert u_ref[0, 0] == pytest.approx(1.0, abs=1e-12) and s_ref[1, 0] == pytest.approx(1.5, abs=1e-12)
    assert abs(u[0, 0] - 1.0) < FEAS and abs(s[1, 0] - 1.5) < FEAS
    assert np.abs(np.delete(s.ravel(), H)).max() < FEAS  # every other slack stays 0
    # the rest of OSQP's answer is loose here: the scaled solve stalls, the unscaled rescue stops at its
    # tolerance, which the conflict's multiplier (SLACK_WEIGHT * 1.5) scales up (measured: u_1 0.53 rad/s
    # from the optimum, u_0's free joint 0.034)
    assert qp._rescue is not None and np.abs(u - u_ref).max() < 0.6
    # the stall solver (Clarabel, here with both OSQP solves allowed one iteration) answers the optimum
    ip = _qp(n, H, dt, terms=2, stall_solver="clarabel")
    ip._rescue = ip._setup(0)
    for solver in (ip.solver, ip._rescue):
        solver.update_settings(max_iter=1)
    u, _, s = _answer(ip, ip.solve(q, ref, g, rhs, None, 0))
    assert np.abs(u - u_ref).max() < 5e-5 and np.abs(s - s_ref).max() < 1e-4


def test_linear_slack_price_meets_a_soft_row_exactly_below_its_price():
    """``slack_price``: the slacks priced linearly (an exact penalty). A soft row that can be met, pulled
    against by a tracking cost whose multiplier stays below the price, is met exactly (slack 0), where the
    default quadratic price lets it give way by multiplier / SLACK_WEIGHT (here 3.4e-3 rad/s); beyond the
    price it gives way."""
    n, H, dt = 2, 5, 0.1
    g = np.zeros((H, n))
    g[0] = [1.0, 0.0]
    rhs = np.full(H, -np.inf)
    rhs[0] = 2.0
    q, ref = np.zeros(n), np.tile([-3.0, 0.0], (H, 1))

    def solve(Q, price):
        qp = SparseQP(
            n,
            H,
            dt,
            Q * np.eye(n),
            1e-3 * np.eye(n),
            np.full(n, 10.0),
            np.full(n, -5.0),
            np.full(n, 5.0),
            slack_price=price,
        )
        res = qp.solve(q, ref, g, rhs, None, hard=None)
        assert str(res.info.status) == "solved"
        return res.x[0], res.x[2 * H * n]  # u_0 along g, the row's slack

    u0, slack = solve(100.0, 1e3)  # the tracking cost's pull on u_0 stays below 1e3
    assert u0 >= 2.0 - 1e-4 and abs(slack) < 1e-4
    u0, slack = solve(100.0, None)
    assert 2.0 - 1e-2 < u0 < 2.0 - 1e-3 and slack > 1e-3
    u0, slack = solve(1e5, 1e3)
    assert u0 < 1.9 and slack > 0.1


def test_proximal_term_is_the_cost_it_names():
    """``proximal`` adds (w / 2) |u - warm|^2: with no row binding, OSQP's answer is the least-squares one
    of the whole cost, solved densely here; without it, the plain least-squares one."""
    n, H, dt, w = 2, 4, 0.1, 0.5
    R = 1e-3 * np.eye(n)
    qp = SparseQP(n, H, dt, np.eye(n), R, np.full(n, 10.0), np.full(n, -5.0), np.full(n, 5.0), proximal=w)
    q, goal = np.array([0.1, -0.1]), np.array([0.6, 0.4])
    warm = np.random.default_rng(0).uniform(-2, 2, H * n)
    res = qp.solve(q, np.tile(goal, (H, 1)), np.zeros((H, n)), np.full(H, -np.inf), warm)
    # x_k = q + dt sum_{j<k} u_j (k = 1..H): cost sum |x_k - goal|^2 / 2 + u^T R u / 2 + w |u - warm|^2 / 2
    S = dt * np.kron(np.tril(np.ones((H, H))), np.eye(n))
    r = np.tile(goal - q, H)
    A = S.T @ S + np.kron(np.eye(H), R) + w * np.eye(H * n)
    u = np.linalg.solve(A, S.T @ r + w * warm)
    assert np.allclose(res.x[: H * n], u, atol=1e-3)
    plain = SparseQP(n, H, dt, np.eye(n), R, np.full(n, 10.0), np.full(n, -5.0), np.full(n, 5.0))
    far = plain.solve(q, np.tile(goal, (H, 1)), np.zeros((H, n)), np.full(H, -np.inf), warm).x[: H * n]
    u_plain = np.linalg.solve(S.T @ S + np.kron(np.eye(H), R), S.T @ r)  # warm only starts the solver
    assert np.allclose(far, u_plain, atol=1e-3) and np.abs(u - u_plain).max() > 0.1
    assert np.linalg.norm(far - warm) > np.linalg.norm(res.x[: H * n] - warm) + 0.1  # it pulls the answer towards warm


def test_x_scale_is_the_gain_on_the_state():
    """A row on x_1 with gain c = 1 / dt: g^T u_1 + c g^T x_1 >= 5 (g = e_1), the reference at -0.3. x_1 is
    u_0's and stays near the reference (-0.2999); the row is met by u_1 = 5 + 10 * 0.2999 = 7.9989, the
    closed-form optimum's split."""
    n, H, dt = 2, 3, 0.1
    qp = _qp(n, H, dt, terms=2)
    q, ref = np.zeros(n), np.tile([-0.3, -0.3], (H, 1))
    g = np.zeros((2, H, n))
    g[1, 1] = [1.0, 0.0]
    rhs = np.full((2, H), -INF)
    rhs[1, 1] = 5.0
    c = np.ones((2, H))
    c[1, 1] = 1 / dt
    u, x, s = _answer(qp, qp.solve(q, ref, g, rhs, None, None, c))
    u_ref, s_ref = _reference(n, H, dt, q, ref, g, rhs, None, {("row", 1, 1)}, x_scale=c)
    assert np.abs(u - u_ref).max() < TOL and abs(s[1, 1] - s_ref[1, 1]) < 1e-6
    assert u_ref[1, 0] == pytest.approx(7.99889, abs=1e-5) and u_ref[0, 0] == pytest.approx(-2.99890, abs=1e-5)
    assert abs(u[1, 0] + x[0, 0] / dt + s[1, 1] - 5.0) < FEAS and abs(x[0, 0] + 0.29989) < 1e-5


@pytest.mark.parametrize("prox", [0.0, 0.3])
def test_update_in_place_answers_as_a_fresh_build(prox):
    """One QP fed a sequence of steps (states, references, rows, rhs, hard term, gains, warm starts) answers
    each as a QP built afresh for that step alone does, and holds the fresh one's matrix and bounds bit for
    bit."""
    n, H, dt, T = 2, 4, 0.1, 2  # R = 1e-2: every input's curvature >= 1e-2, so OSQP's tolerance is TOL's
    make = lambda: _qp(n, H, dt, u_max=1.5, lower=-1.0, upper=1.0, terms=T, R=1e-2, proximal=prox)  # noqa: E731
    live = make()
    rng = np.random.default_rng(7)
    for step in range(6):
        q = rng.uniform(-0.5, 0.5, n)
        ref = np.tile(rng.uniform(-1, 1, n), (H, 1))
        g = rng.normal(size=(T, H, n))
        g /= np.linalg.norm(g, axis=-1, keepdims=True)
        rhs = rng.uniform(-0.5, 0.3, (T, H))
        rhs[:, 2:] = -INF
        hard = [0, 1, None][step % 3]
        c = rng.uniform(1, 4, (T, H))
        warm = rng.uniform(-1, 1, H * n) if step % 2 else None
        a = live.solve(q, ref, g, rhs, warm, hard, c)
        fresh = make()
        b = fresh.solve(q, ref, g, rhs, warm, hard, c)
        assert solved(a) and solved(b), (step, a.info.status, b.info.status)
        assert np.array_equal(live.Ax, fresh.Ax) and np.array_equal(live.l, fresh.l) and np.array_equal(live.u, fresh.u)
        assert np.abs(a.x - b.x).max() < TOL, (step, np.abs(a.x - b.x).max())
        z = live._current_A() @ a.x  # feasible to OSQP's tolerance
        assert np.all(z >= live.l - FEAS) and np.all(z <= live.u + FEAS), step


def test_interior_point_solve_meets_osqp_on_a_small_qp():
    """The two solvers fed the same QP (bounds two-sided, one-sided, equal and infinite) give the same
    optimum."""
    import osqp
    import scipy.sparse as sp

    rng = np.random.default_rng(0)
    n = 6
    M = rng.normal(size=(n, n))
    P = sp.triu(sp.csc_matrix(M @ M.T + np.eye(n)), format="csc")
    q = rng.normal(size=n)
    A = sp.csc_matrix(rng.normal(size=(5, n)))
    l = np.array([-1.0, -np.inf, 0.2, -0.5, -np.inf])
    u = np.array([1.0, 0.3, 0.2, np.inf, np.inf])
    ref = osqp.OSQP()
    ref.setup(P=P, q=q, A=A, l=l, u=u, verbose=False, eps_abs=1e-9, eps_rel=1e-9, max_iter=200000, polishing=True)
    x_osqp = ref.solve().x
    ans = interior_point_solve(P, q, A, l, u)
    assert ans.info.status == "solved"
    assert np.allclose(ans.x, x_osqp, atol=1e-5)
    z = A @ ans.x
    assert np.all(z >= l - 1e-7) and np.all(z <= u + 1e-7) and abs(z[2] - 0.2) < 1e-7


def test_a_time_limit_stops_the_solve():
    """``until`` in the past: no solve is started (status TIMED_OUT); far ahead: solved as without one; a
    limit passed to OSQP does not stay on the solver for the next solve without one."""
    import time

    from cssdf.control.qp import TIMED_OUT

    qp = _qp(H=20)
    q, ref = np.zeros(2), np.ones((20, 2))
    g, rhs = np.zeros((20, 2)), np.full((1, 20), -INF)
    late = qp.solve(q, ref, g, rhs, None, None, until=time.perf_counter() - 1.0)
    assert str(late.info.status) == TIMED_OUT and late.x is None and not solved(late)
    roomy = qp.solve(q, ref, g, rhs, None, None, until=time.perf_counter() + 10.0)
    free = qp.solve(q, ref, g, rhs, None, None)
    assert solved(roomy) and solved(free) and np.allclose(roomy.x, free.x, atol=TOL)
    assert qp.solver.settings.time_limit == pytest.approx(1e10)
