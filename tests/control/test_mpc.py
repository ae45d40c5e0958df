"""SafeMPC: the QP is the paper's problem, the barrier holds, bad input is answered clearly (the QP
itself: tests/control/test_qp.py)."""

import numpy as np
import pytest

import cssdf
from cssdf.control import SafeMPC
from cssdf.control.mpc import COARSE_FROM
from cssdf.errors import DofMismatchError, InvalidInputError, NonFiniteInputError, ShapeError
from cssdf.scenes.primitives import Circle
from cssdf.scenes.scene import scene_2d


@pytest.fixture(scope="module")
def field():
    return cssdf.load_field("planar2")


def test_barrier_row_holds_at_every_step(field):
    """The k = 0 row, the one evaluated at the measured state, holds for the applied input."""
    sc = scene_2d([Circle(np.array([4.6, 2.2]), 0.4)])
    pts = sc.point_cloud(0.05)
    mpc = SafeMPC(field, horizon=5, dt=0.01, gamma=0.05, deadline_s=10.0)
    q, goal = np.array([0.0, 0.3]), np.array([1.5, 0.3])
    ch = cssdf.ExactChecker(field.robot)
    near = 0
    for _ in range(150):
        u = mpc.step(q, goal, pts)
        info = mpc.last_info
        assert "fallback" not in info.status, info
        if info.index != -2:  # a term within its truncation: its row applies (elsewhere none can bind)
            near += 1
            d = field.query(q.astype(np.float32), pts)
            assert float(np.asarray(d.gradient) @ u) >= mpc.gamma + info.rho - info.phi - 1e-3
        assert np.all(np.abs(u) <= mpc.u_max + 1e-9)
        q = q + 0.01 * u
        assert not ch.scene_collision(q, sc)
    assert near >= 100 and info.phi > 0


def test_moves_away_from_an_approaching_obstacle(field):
    """A circle moving towards the still arm: the controller leaves the goal to keep clear."""
    mpc = SafeMPC(field, horizon=10, dt=0.01, gamma=0.05, deadline_s=10.0)
    ch = cssdf.ExactChecker(field.robot)
    q = np.array([0.0, 0.0])
    moved = 0.0
    for k in range(200):
        c = np.array([6.5 - 0.01 * k * 1.5, 0.5])  # 1.5 m/s towards the arm's tip along x
        sc = scene_2d([Circle(c, 0.3)])
        u = mpc.step(q, np.zeros(2), sc.point_cloud(0.05))
        q = q + 0.01 * u
        moved = max(moved, float(np.abs(q).max()))
        assert not ch.scene_collision(q, sc)
    assert moved > 0.05


def test_bad_input(field):
    with pytest.raises(InvalidInputError):
        SafeMPC(field, horizon=0)
    with pytest.raises(InvalidInputError):
        SafeMPC(field, dt=-1.0)
    with pytest.raises(ShapeError):
        SafeMPC(field, Q=np.eye(3))
    for bad in (-0.1, float("nan"), float("inf")):
        with pytest.raises(InvalidInputError, match="proximal"):
            SafeMPC(field, horizon=3, proximal=bad)
        with pytest.raises(InvalidInputError, match="anticipation"):
            SafeMPC(field, horizon=3, anticipation=bad)
        with pytest.raises(InvalidInputError, match="slack_price"):
            SafeMPC(field, horizon=3, slack_price=bad)
    for bad in (0, 2.5, True):
        with pytest.raises(InvalidInputError, match="max_iter"):
            SafeMPC(field, horizon=3, max_iter=bad)
    assert SafeMPC(field, horizon=3, max_iter=7)._qp_for(2 + SafeMPC(field).minima).solver.settings.max_iter == 7
    mpc = SafeMPC(field, horizon=3)
    with pytest.raises(NonFiniteInputError):
        mpc.step(np.array([np.nan, 0.0]), np.zeros(2), None)
    with pytest.raises(DofMismatchError):
        mpc.step(np.zeros(3), np.zeros(2), None)
    with pytest.raises(ShapeError):
        mpc.step(np.zeros(2), np.zeros((4, 2)), None)
    u = mpc.step(np.zeros(2), np.ones(2), np.zeros((0, 2)))  # an empty cloud: the self term only
    assert u.shape == (2,) and np.all(np.isfinite(u))
    pts = np.array([[4.0, 1.0], [np.nan, 0.0]])
    assert np.all(np.isfinite(mpc.step(np.zeros(2), np.ones(2), pts)))  # NaN rows dropped
    mpc.reset()
    assert mpc.last_info.steps == 0


def test_fallback_when_the_qp_is_infeasible(field):
    """Joint limits that cannot be met by any velocity (the state is outside them): OSQP reports
    infeasible, the documented fallback answers, counted."""
    mpc = SafeMPC(field, horizon=2, u_max=0.01)
    q = np.array([np.pi + 0.5, 0.0])  # outside the box by more than dt * u_max
    u = mpc.step(q, np.zeros(2), None)
    assert "fallback" in mpc.last_info.status and mpc.last_info.fallbacks == 1
    assert np.all(np.abs(u) <= 0.01 + 1e-12)


def _stall_case():
    """A circle whose sphere model holds the arm at q (phi -0.036): the hard row binds. -> (points, q, goal)."""
    return scene_2d([Circle(np.array([4.6, 2.2]), 0.4)]).point_cloud(0.05), np.array([0.35, 0.1]), np.array([0.5, 0.0])


def _stall_osqp(mpc):
    """Both OSQP solves of ``mpc``'s horizon QP (the self term, one cloud and its further minima, as set up
    by ``reset``) allowed one iteration: they stop short."""
    qp = mpc._qp_for(2 + mpc.minima)
    qp._rescue = qp._setup(0)
    for solver in (qp.solver, qp._rescue):
        solver.update_settings(max_iter=1)


def test_one_step_qp_answers_where_the_horizon_qp_stalls(field):
    """H > 1: where OSQP stops short on the whole horizon (here: one iteration allowed, both solvers),
    the k = 0 rows alone are solved (status "one-step"), counted as a fallback, and the hard row holds."""
    pts, q, goal = _stall_case()
    mpc = SafeMPC(field, horizon=10, deadline_s=10.0)
    mpc.step(q, goal, pts)
    mpc.reset()  # sets the horizon QP up afresh
    _stall_osqp(mpc)
    u = mpc.step(q, goal, pts)
    info = mpc.last_info
    assert info.status.startswith("one-step") and info.fallbacks == 1
    assert np.all(np.abs(u) <= mpc.u_max + 1e-9) and np.linalg.norm(u) > 0
    d = field.query(q[None], pts)
    assert float(d.distance[0]) == pytest.approx(-0.0357, abs=1e-4)  # within the truncation: the row applies
    g = d.gradient[0] / np.linalg.norm(d.gradient[0])  # the leading term's k = 0 row holds for the applied input
    assert g @ u >= mpc.gamma - float(d.distance[0]) - 1e-3


def test_interior_point_answers_the_qp_where_osqp_stalls(field):
    """``stall_solver="clarabel"``: where both OSQP solves stop short (one iteration allowed), the horizon
    QP itself is solved by the interior-point method -- no fallback, counted in ``interior_point`` -- and
    its answer is the QP's optimum: the one OSQP reaches when allowed to converge."""
    pts, q, goal = _stall_case()
    reference = SafeMPC(field, horizon=10, deadline_s=10.0)
    u_ref = reference.step(q, goal, pts)
    assert reference.last_info.status == "solved"
    mpc = SafeMPC(field, horizon=10, stall_solver="clarabel", deadline_s=10.0)
    _stall_osqp(mpc)
    u = mpc.step(q, goal, pts)
    info = mpc.last_info
    assert info.status == "solved" and info.fallbacks == 0 and info.interior_point == 1
    assert np.allclose(u, u_ref, atol=2e-3)
    mpc.reset()
    assert mpc.last_info.interior_point == 0
    with pytest.raises(InvalidInputError, match="stall_solver must be None or one of clarabel, got 'ecos'"):
        SafeMPC(field, horizon=3, stall_solver="ecos")


def test_interior_point_without_its_extra_is_a_clear_error(field, monkeypatch):
    import sys

    from cssdf.errors import MissingDependencyError

    monkeypatch.setitem(sys.modules, "clarabel", None)  # as if not installed: import raises ImportError
    with pytest.raises(MissingDependencyError, match=r"pip install 'cssdf\[ipm\]'"):
        SafeMPC(field, horizon=3, stall_solver="clarabel")


def test_truncations_cover_a_step_at_the_speed_limit(field):
    """phi is 1-Lipschitz: a term beyond its truncation stays above its margin after a step at the speed
    limit, the truncation grows with the term's closing speed, and never beyond max_distance."""
    for H, dt in ((1, 0.01), (10, 0.05)):
        mpc = SafeMPC(field, horizon=H, dt=dt, gamma=0.05)
        speed = float(np.linalg.norm(mpc.u_max))
        still, fast = mpc.truncations(np.array([0.0, 1.0, 100.0]))[[0, 1]], mpc.truncations(np.array([100.0]))
        assert still[0] - dt * speed > mpc.gamma
        assert still[1] - dt * (speed + 1.0) > mpc.gamma + mpc.anticipation * 1.0
        assert still[1] > still[0] and fast[0] == mpc.max_distance


def test_voxel_option_downsamples_the_cloud(field):
    sc = scene_2d([Circle(np.array([4.6, 2.2]), 0.4)])
    dense = sc.point_cloud(0.005)
    q, goal = np.array([0.0, 0.3]), np.array([1.5, 0.3])
    coarse = SafeMPC(field, horizon=3, voxel=0.05, deadline_s=10.0)  # no cut: the status is the QP's
    plain = SafeMPC(field, horizon=3)
    assert len(coarse._points(dense)) < len(dense) / 4 and len(plain._points(dense)) == len(dense)
    u = coarse.step(q, goal, dense)
    assert np.all(np.isfinite(u)) and coarse.last_info.status == "solved"
    with pytest.raises(InvalidInputError, match="voxel must be a finite number > 0"):
        SafeMPC(field, voxel=-0.01)


def test_a_barrier_per_cloud(field):
    """Two clouds (a static map, a second obstacle) and the self term: every step says which term decides,
    its index points into that cloud, the arm reaches a goal between the two without touching either,
    and every term stays clear of its margin by the field."""
    # two circles just beyond the tip's reach on either side of the way (at +-0.15 rad): the tip must dip
    a, b = (Circle(6.5 * np.array([np.cos(t), np.sin(t)]), 0.4) for t in (0.15, -0.15))
    clouds = [scene_2d([a]).point_cloud(0.05), scene_2d([b]).point_cloud(0.05)]
    mpc = SafeMPC(field, horizon=5, dt=0.01, gamma=0.05, deadline_s=10.0)
    ch = cssdf.ExactChecker(field.robot)
    both = scene_2d([a, b])
    q, goal = np.array([-0.6, 0.0]), np.array([0.6, 0.0])
    seen = set()
    for _ in range(250):
        u = mpc.step(q, goal, clouds)
        info = mpc.last_info
        seen.add(info.cloud)
        if info.cloud >= 0 and info.index >= 0:
            cloud = clouds[info.cloud]
            d = field.query(q.astype(np.float32), cloud[info.index : info.index + 1], self_term=False)
            assert abs(float(d.distance) - info.phi) < 1e-5  # the deciding point, in its own cloud
        q = q + 0.01 * u
        assert not ch.scene_collision(q, both)
        for cloud in clouds:
            assert float(field.query(q.astype(np.float32), cloud, self_term=False).distance) > 0
    assert {0, 1} <= seen
    assert np.linalg.norm(q - goal) < 0.02 and info.fallbacks == 0


def test_rows_for_nearby_minima_keep_the_next_point_clear(field):
    """Two points 0.7 m apart at nearly the same value: the row on the nearest alone lets the step walk
    into the other (its value falls from 0.059 to 0.040 rad in one step, below gamma); with a row per
    separated minimum the step keeps every point out of its margin (a case found by random search over
    planar2 states)."""
    q, goal = np.array([-1.69702626, -1.98607311]), np.array([-2.50315962, -1.94868148])
    pts = np.array([[-0.6223594, -2.3144631], [0.05198596, -2.0759742]], np.float32)
    phi = field.pointwise(q[None].astype(np.float32), pts)[0]
    assert phi.min() > 0.055 and abs(phi[0] - phi[1]) < 0.002
    after = {}
    for m in (0, 1, 3):
        mpc = SafeMPC(field, horizon=1, dt=0.01, gamma=0.05, minima=m, deadline_s=10.0)
        u = mpc.step(q, goal, pts)
        assert mpc.last_info.status == "solved"
        after[m] = field.pointwise((q + 0.01 * u)[None].astype(np.float32), pts)[0]
    assert after[0].min() < mpc.gamma - 0.005
    for m in (1, 3):
        assert after[m].min() >= mpc.gamma - 1e-3
    with pytest.raises(InvalidInputError, match="minima"):
        SafeMPC(field, minima=-1)
    with pytest.raises(InvalidInputError, match="separation"):
        SafeMPC(field, separation=0.0)


def test_closing_speed_is_asked_within_closing_ahead_only(field):
    """Rows at predicted states beyond ``CLOSING_AHEAD`` (0.2 s) ask the barrier of the cloud as seen now,
    without the closing speed: the rows of a cloud closing at 0.5 rad/s are those of a still one beyond
    x_19, and ask exactly ``rho (c A + 1)`` more before."""
    square = scene_2d([Circle(np.array([1.4, 1.2]), 0.3)]).point_cloud(0.05).astype(np.float32)
    q, goal = np.array([0.3, 0.6]), np.array([0.9, -0.4])
    rows = {}
    for rho in (0.0, 0.5):
        # one truncation for both (the cap): a closing term is otherwise asked farther out
        mpc = SafeMPC(field, horizon=30, dt=0.01, minima=0, lookahead=None, deadline_s=10.0, truncation_margin=0.3)
        assert mpc._ahead.sum() == 20
        mpc._closing.reset(2)
        mpc._closing.rho[:] = [0.0, rho]  # kept at the first step (no earlier answer to compare with)
        qp = mpc._qp_for(2)

        def capture(*a, _solve=qp.solve, _key=rho, **k):  # solve's rhs (T, H) and row gains c (T, H)
            rows[_key] = (a[3].copy(), a[6].copy())
            return _solve(*a, **k)

        qp.solve = capture
        mpc.step(q, goal, square)
    (still, _), (closing, c) = rows[0.0], rows[0.5]
    live = np.isfinite(closing[1])
    assert live[:20].any() and live[20:].any()  # the cloud's rows are active before and after 0.2 s
    assert np.array_equal(still[:, 20:], closing[:, 20:])
    gap = closing[1, :20][live[:20]] - still[1, :20][live[:20]]
    assert np.allclose(gap, 0.5 * (c[1, :20][live[:20]] * mpc.anticipation + 1))


def _near_case():
    """planar2 beside a circle (its term within the truncation): -> (points, q, goal)."""
    return scene_2d([Circle(np.array([4.6, 2.2]), 0.4)]).point_cloud(0.05), np.array([0.3, 0.2]), np.array([0.6, 0.0])


def test_the_field_is_asked_at_the_measured_state_only(field, monkeypatch):
    """The field's work a step does not depend on H: the same queries, each of one configuration, at
    H = 1 and H = 40, and every predicted state's rows are the measured state's tangent planes (one
    direction per row along the horizon)."""
    pts, q, goal = _near_case()
    calls = {}
    for H in (1, 40):
        mpc = SafeMPC(field, horizon=H, lookahead=None, deadline_s=10.0)
        seen = []
        query, minima = field.query, field.minima

        def counted(x, *a, _f=query, **k):
            seen.append(np.atleast_2d(x).shape[0])
            return _f(x, *a, **k)

        def counted_minima(x, *a, _f=minima, **k):
            seen.append(np.atleast_2d(x).shape[0])
            return _f(x, *a, **k)

        monkeypatch.setattr(field, "query", counted)
        monkeypatch.setattr(field, "minima", counted_minima)
        qp = mpc._qp_for(2 + mpc.minima)
        got = {}

        def capture(*a, _solve=qp.solve, **k):
            got["g"] = np.asarray(a[2]).copy()
            return _solve(*a, **k)

        qp.solve = capture
        mpc.step(q, goal, pts)
        monkeypatch.undo()
        calls[H] = seen
        assert mpc.last_info.phi < mpc.max_distance  # near: rows in play
        assert (got["g"] == got["g"][:, :1]).all()  # the same direction at every predicted state
    assert calls[1] == calls[40] and set(calls[1]) == {1} and len(calls[1]) >= 2


def test_the_deadline_cuts_what_the_answer_does_not_rest_on(field):
    """A deadline already past: the k = 0 rows and the further minima are still asked (the answer's
    safety), the look-ahead's due choice is paused, counted; the QPs still answer (the horizon QP gets
    its minimum time, the one-step QP is never cut), and the leading row holds."""
    pts, q, goal = _near_case()
    mpc = SafeMPC(field, horizon=10, deadline_s=1e-7)
    moving = [pts, pts + np.float32([0.0, 0.01])]  # a cloud the look-ahead sees: its choice is due at step 0
    asked = []
    minima = field.minima
    field.minima = lambda *a, **k: asked.append(1) or minima(*a, **k)
    try:
        u = mpc.step(q, goal, moving[0])
    finally:
        del field.minima
    info = mpc.last_info
    assert asked and "minima" not in info.cut  # the further minima: asked though the step is late
    assert "lookahead" in info.cut and info.deadline_hits == 1
    assert info.status == "solved" or info.status.startswith("one-step")
    assert np.all(np.isfinite(u)) and np.all(np.abs(u) <= mpc.u_max + 1e-9)
    d = field.query(q[None], moving[0])
    g = d.gradient[0] / np.linalg.norm(d.gradient[0])  # the leading term's k = 0 row holds
    assert g @ u >= mpc.gamma - float(d.distance[0]) - 1e-3
    assert mpc.lookahead._pending is not None  # the choice goes on at the next step
    roomy = SafeMPC(field, horizon=10, deadline_s=1.0)
    roomy.step(q, goal, moving[0])
    assert roomy.last_info.cut == "" and roomy.last_info.status == "solved" and roomy.last_info.deadline_hits == 0


def test_reset_forgets_the_last_episode(field):
    """After ``reset`` a controller answers exactly as a new one: OSQP's iterates and adapted step size
    from the last episode would otherwise be the next episode's first warm start."""
    square = scene_2d([Circle(np.array([2.2, 1.6]), 0.3)]).point_cloud(0.05).astype(np.float32)
    goal = np.array([0.9, -0.4])

    def episode(mpc, start, shift):
        q, out = np.array(start, np.float64), []
        for k in range(40):
            q = q + 0.01 * mpc.step(q, goal, square + np.float32([-0.02 * k + shift, 0.0]))
            out.append(q.copy())
        return np.array(out)

    # a deadline that never cuts: with one that does, a step's answer depends on how long it took
    fresh = episode(SafeMPC(field, horizon=10, dt=0.01, deadline_s=10.0), [0.1, 0.5], 0.0)
    used = SafeMPC(field, horizon=10, dt=0.01, deadline_s=10.0)
    episode(used, [0.6, -0.2], 0.3)
    used.reset()
    assert np.array_equal(episode(used, [0.1, 0.5], 0.0), fresh)


def test_a_moving_cloud_is_asked_from_need_with_the_closing_speed_of_a_coarse_copy(field, monkeypatch):
    """``moving_truncation="coarse"`` (the default): a circle closing in on the arm at 1.5 m/s is asked at
    the truncation its closing speed needs, that speed measured on a coarse copy out to ``max_distance``
    before the circle's own term enters -- also where the camera holds each frame for 3 steps -- and the
    arm keeps clear of it as with the cloud asked out to ``max_distance`` itself (``"cap"``); a circle
    passing 0.25-0.3 rad away (no row can bind) costs fewer network rows than asking it out to
    ``max_distance``. A cloud of fewer than ``COARSE_FROM`` points is asked out to ``max_distance`` itself."""
    from cssdf.field.distance_field import DistanceField

    rows = [0]
    query = DistanceField._query

    def counted(self, *a, stats):
        out = query(self, *a, stats=True)
        rows[0] += out[1].evaluated
        return out if stats else (out[0], None)

    monkeypatch.setattr(DistanceField, "_query", counted)
    ch = cssdf.ExactChecker(field.robot)
    entered, spent = {}, {}
    cases = (
        ("closing", 1, lambda k: (6.5 - 0.015 * k, 0.5)),
        ("closing, 33 Hz camera", 3, lambda k: (6.5 - 0.015 * k, 0.5)),
        ("passing", 1, lambda k: (2.5 + 0.005 * k, 1.6)),
    )
    for mode in ("coarse", "cap"):
        for case, hold, centre in cases:
            mpc = SafeMPC(field, horizon=5, dt=0.01, deadline_s=10.0, lookahead=None, moving_truncation=mode)
            rows[0], q = 0, np.array([0.0, 0.0])
            base = float(mpc.truncations(np.zeros(2))[1])
            for k in range(120):
                sc = scene_2d([Circle(np.array(centre(k)), 0.3)])
                if k % hold == 0:  # a new frame (377 points)
                    seen = scene_2d([Circle(np.array(centre(k)), 0.3)]).point_cloud(0.005)
                q = q + 0.01 * mpc.step(q, np.zeros(2), seen)
                assert not ch.scene_collision(q, sc), (mode, case, k)
                if mode == "coarse" and case not in entered and mpc.last_info.index >= 0:  # its own term is in
                    entered[case] = (float(mpc._coarse_closing.rho[1]), float(mpc._tau[1]))
            spent[mode, case] = rows[0]
    for case in ("closing", "closing, 33 Hz camera"):  # the coarse copy saw it coming
        assert entered[case][0] > 0.5 and entered[case][1] > base, (case, entered)
    assert spent["coarse", "passing"] < 0.8 * spent["cap", "passing"], spent
    mpc = SafeMPC(field, horizon=5, dt=0.01, deadline_s=10.0, lookahead=None)
    for k in range(3):
        small = scene_2d([Circle(np.array([2.5 + 0.005 * k, 1.6]), 0.3)]).point_cloud(0.02)  # 95 points
        assert len(small) < COARSE_FROM
        mpc.step(np.zeros(2), np.zeros(2), small)
        assert mpc._tau[1] == mpc.max_distance  # a cloud new or moved: asked out to max_distance
