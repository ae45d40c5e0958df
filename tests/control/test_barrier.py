"""The MPC's barrier terms: one per term of eq. 4 (the self term, each cloud), their truncation, closing
speeds and directions."""

import numpy as np
import pytest

import cssdf
from cssdf.control.barrier import ClosingSpeed, nearby_minima, term_rows, unit_directions
from cssdf.control.screen import Screen
from cssdf.field import FAR
from cssdf.scenes.primitives import Circle
from cssdf.scenes.scene import scene_2d


@pytest.fixture(scope="module")
def field():
    return cssdf.load_field("planar2")


def test_a_term_per_cloud_and_the_self_term(field):
    """At the measured state: each term alone at its own truncation, the smallest leading (eq. 4's
    minimum), indices into the term's own cloud, and a term the screen dismisses is far by its own query."""
    near = scene_2d([Circle(np.array([3.0, 2.0]), 0.4)]).point_cloud(0.05).astype(np.float32)
    other = scene_2d([Circle(np.array([3.0, -2.6]), 0.4)]).point_cloud(0.05).astype(np.float32)
    far = scene_2d([Circle(np.array([-4.0, -4.0]), 0.3)]).point_cloud(0.05).astype(np.float32)
    clouds = [near, None, far, other]
    tau = np.array([0.3, 0.25, 0.25, 0.25, 0.25])
    screen = Screen(field.robot)
    leads = []
    for x in (np.array([0.1, 0.6]), np.array([0.2, 0.6]), np.array([-0.5, 0.3])):
        rows = term_rows(field, x, clouds, tau, screen)
        assert rows.phi.shape == (5,) and rows.grad.shape == (5, 2) and rows.index.shape == (5,)
        union = field.query(x, np.concatenate([near, far, other]), max_distance=0.3)
        assert rows.lead.sum() == 1 and not (rows.far & rows.lead).any()
        lead = int(rows.lead.argmax())
        leads.append(lead)
        assert rows.phi[lead] == pytest.approx(float(union.distance), abs=1e-6)  # the smallest term is eq. 4's
        for t, pts in ((0, None), (1, near), (3, far), (4, other)):
            alone = field.query(x, pts, max_distance=float(tau[t]), self_term=t == 0)
            if rows.far[t]:
                assert int(alone.index) == FAR and rows.phi[t] == tau[t] and not rows.grad[t].any()
            else:
                assert rows.phi[t] == pytest.approx(float(alone.distance), abs=1e-6)
                assert rows.index[t] == int(alone.index)  # into its own cloud
                assert np.allclose(rows.grad[t], np.asarray(alone.gradient), atol=1e-5)
        assert rows.far[2] and rows.phi[2] == 0.25  # nothing seen
        assert rows.far[3]  # the far circle: dismissed by the screen
    assert leads[0] == 1 and leads[-1] == 4  # near leads the first state, other the last


def test_nearby_minima_are_the_cloud_without_the_points_taken(field):
    """Each further minimum is the deciding point of its cloud without the points within the separation
    of those already taken; where a cloud's term is far, or nothing is left within the truncation, the
    row is far (inactive)."""
    near = (
        scene_2d([Circle(np.array([3.0, 2.0]), 0.4), Circle(np.array([3.6, -1.4]), 0.4)])
        .point_cloud(0.05)
        .astype(np.float32)
    )
    far = scene_2d([Circle(np.array([-4.0, -4.0]), 0.3)]).point_cloud(0.05).astype(np.float32)
    tau, sep = np.full(3, 0.3), 0.3
    clouds = [near, far]
    screen = Screen(field.robot)
    further = 0
    for x in (np.array([0.1, 0.6]), np.array([0.2, 0.6]), np.array([-0.2, 0.3]), np.array([-0.3, 0.0])):
        terms = term_rows(field, x, clouds, tau, screen)
        extra = nearby_minima(field, x, clouds, terms, tau, sep, 3)
        assert extra.phi.shape == (6,) and extra.grad.shape == (6, 2) and np.array_equal(extra.term, [1, 1, 1, 2, 2, 2])
        assert extra.far[3:].all() and (extra.phi[3:] == 0.3).all()  # the far cloud has no rows
        taken = [near[terms.index[1]]] if not terms.far[1] else []
        for j in range(3):
            if not taken or extra.far[j]:
                assert extra.far[j:3].all() and not extra.grad[j:3].any()
                break
            keep = np.all([np.linalg.norm(near - p, axis=1) >= sep for p in taken], axis=0)
            ref = field.query(x, near[keep], max_distance=0.3, self_term=False)
            assert int(ref.index) >= 0 and abs(extra.phi[j] - float(ref.distance)) < 1e-6
            assert np.allclose(extra.grad[j], np.asarray(ref.gradient), atol=1e-5)
            assert extra.phi[j] >= terms.phi[1]  # a minimum over fewer points
            taken.append(near[keep][int(ref.index)])
            further += 1
        none = nearby_minima(field, x, clouds, terms, tau, sep, 0)
        assert none.phi.shape == (0,) and none.term.shape == (0,)
    assert further >= 2  # the second circle gives a further minimum


def test_closing_speed_tells_own_motion_from_an_approaching_obstacle():
    dt, tau = 0.01, 0.35
    cs = ClosingSpeed(dt, smoothing=0.5)
    g = np.array([[1.0, 0.0], [0.0, 1.0]])  # two terms, unit gradients along different joints
    q = np.zeros(2)
    for k in range(40):
        # term 0 static: its phi changes only by the robot's own motion (q_0 grows at 1 rad/s);
        # term 1 closes in at 0.5 rad/s while the robot does not move along joint 2
        phi = np.array([0.2 + 0.01 * k, 0.3 - 0.005 * k])
        rho = cs.update(q, phi, g, np.zeros(2, bool))
        q = q + dt * np.array([1.0, 0.0])
    assert abs(rho[0]) < 1e-9 and abs(rho[1] - 0.5) < 1e-6
    rho = cs.update(q, np.array([tau, tau]), g, np.ones(2, bool))  # both beyond the truncation: no closing speed
    assert (rho == 0).all()
    assert cs.update(q, np.array([0.1]), g[:1], np.zeros(1, bool)).shape == (
        1,
    )  # another number of terms: started afresh


def test_closing_speed_by_unit_directions_holds_the_barrier_where_the_gradient_is_short():
    # 1-D: phi(q, t) = 0.3 + |g| q - c t with |g| = 0.45 (a network gradient near contact, planar2's run 93),
    # an obstacle closing at c = 0.1 rad/s; the rows' row along the unit direction, u >= gamma - phi + rho
    dt, gamma, c, short = 0.01, 0.05, 0.1, 0.45

    def settle(model):
        cs, q, phi = ClosingSpeed(dt, smoothing=0.5), np.zeros(1), 0.0
        for k in range(1500):
            phi = 0.3 + short * q[0] - c * k * dt
            rho = cs.update(q, np.array([phi]), np.array([[model]]), np.zeros(1, bool))
            q = q + dt * max(0.0, gamma - phi + rho[0])
        return phi

    assert settle(1.0) > gamma - 1e-3  # the rows' unit model: the shortfall counts as closing
    assert settle(short) < gamma - 0.1  # the raw gradient explains the shortfall away: phi sinks below gamma


def test_unit_directions():
    g = np.array([[3.0, 4.0], [1e-4, 0.0], [0.0, 0.0]])
    u = unit_directions(g)
    assert np.allclose(u[0], [0.6, 0.8]) and not u[1:].any()
