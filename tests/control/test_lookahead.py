"""The MPC's look-ahead (control/lookahead.py): the clouds' motion is estimated from what is seen, the
reference is left alone where the straight path stays clear, and replaced by a motion that the predicted
obstacle does not meet where it would not."""

import numpy as np
import pytest

from cssdf.control import SafeMPC
from cssdf.control.lookahead import MIN_FRAMES, CloudMotion, Lookahead, PredictedClouds
from cssdf.control.simulate import MovingObstacle, Sensor
from cssdf.errors import InvalidInputError
from cssdf.experiments.mpc import DT, episode
from cssdf.robots.motion import motion_limits
from cssdf.scenes.primitives import Box, Pose


def _lookahead(field, horizon=5, seconds=2.0):
    lim = motion_limits(field.robot)
    return Lookahead(field, DT, horizon, lim.lower, lim.upper, lim.velocity, 0.05, seconds)


def _finish(choice):
    """Run a choice (a generator: it pauses only at a time limit) to its end -> its value."""
    try:
        while True:
            next(choice)
    except StopIteration as done:
        return done.value


def test_cloud_motion_from_a_depth_camera_and_a_static_map():
    """A box seen as the experiment's camera sees it (near faces, 3 mm noise, up to 30 % of the points
    missing each frame) moving at 0.4 m/s: its velocity within 0.05 m/s after 0.2 s; a static map's is
    0; a cloud not seen has none, and its history starts again when it reappears."""
    v = np.array([0.3, -0.25, 0.0])
    sensor, rng = Sensor(0.01, np.array([-0.6, 0.0, 1.3]), 0.003, 0.3), np.random.default_rng(0)
    static = np.random.default_rng(1).uniform(-1, 1, (500, 3)).astype(np.float32)
    motion = CloudMotion(DT)
    for k in range(20):
        box = Box(np.array([0.1, 0.1, 0.3]), Pose(position=np.array([0.5, 0.2, 0.4]) + v * k * DT))
        est = motion.update([static, sensor.points(box, rng)])
    assert np.linalg.norm(est[0]) < 1e-9
    assert np.linalg.norm(est[1] - v) < 0.05
    assert motion.update([static, None])[1] is None
    again = motion.update([static, sensor.points(box, rng)])[1]
    assert np.all(again == 0.0)  # fewer than MIN_FRAMES frames since it reappeared: taken as static
    assert MIN_FRAMES > 1


def test_the_reference_is_kept_where_the_straight_path_stays_clear(planar_setup):
    field = planar_setup[0]
    look = _lookahead(field)
    q, goal = np.array([0.0, 0.5]), np.array([1.0, 0.8])
    ref = np.tile(goal, (5, 1))
    far = np.array([[5.0, 5.0], [5.1, 5.0]], np.float32)
    assert look.reference(q, ref, [None, far]) is ref
    assert look.last.kept and look.changed == 0
    assert look.reference(q, ref, [None, None]) is ref  # nothing seen: nothing to look ahead at


def test_an_obstacle_coming_at_the_arm_replaces_the_reference_by_a_motion_it_does_not_meet(planar_setup):
    """planar2 stretched along x (two 3 m links), the 0.3 m square coming down at it at 0.8 m/s, the goal
    0.6 rad up through the square: once the square's velocity is estimated, both the straight path and
    standing still meet it as predicted, and the reference becomes a motion whose states keep phi >=
    gamma against the square's predicted positions for 2 s (checked here with the field alone)."""
    field, _, st, _ = planar_setup
    look = _lookahead(field)
    q, goal = np.zeros(2), np.array([0.6, 0.0])
    ref = np.tile(goal, (5, 1))
    square = MovingObstacle(np.array([0.3, 0.3]), np.array([4.5, 1.5]), np.array([0.0, -0.8]))
    for k in range(11):  # the choice is made at steps 0 and 10; by 10 the square's velocity is known
        cloud = st.sensor.points(square.at(k * DT), np.random.default_rng(k))
        out = look.reference(q, ref, [None, cloud])
    assert not look.last.kept and look.last.safe
    t = look.times
    v = np.asarray(square.velocity, np.float32)

    def smallest(path):
        return min(
            float(field.query(x[None].astype(np.float32), cloud + tj * v, grad=False).distance[0])
            for x, tj in zip(path, t)
        )

    u = (out[0] - q) / DT  # the chosen detour's velocity
    detour = look._held[1]
    chosen = look._paths(q, goal, u[None], np.array([detour]), t)[0]
    reach = np.max(np.abs(goal - q) / look.u_max)
    assert smallest(chosen) >= 0.05
    assert smallest(q + np.minimum(t / reach, 1.0)[:, None] * (goal - q)) < 0.05  # the straight path meets it
    assert smallest(np.tile(q, (len(t), 1))) < 0.05  # and so does standing still: the replacement was needed


def test_safe_mpc_with_a_lookahead_on_the_drawn_runs(planar_setup):
    """The experiment's three drawn runs (tracking alone collides in each) at H = 5: with a 2 s look-ahead
    no more colliding steps than without it in any of them, the velocity limits kept, the goal reached in
    runs 0 and 1 (run 2's square passes for 4.45 s across a 5.7 rad motion and the arm, kept near its
    start, misses it: the measured cost, docs/control.md "The look-ahead"); the look-ahead does replace
    the reference; and a look-ahead that is not a positive number of seconds is refused."""
    field, checker, st, runs = planar_setup
    # a deadline that never cuts: the look-ahead's choices as made, whatever the machine's load
    plain = SafeMPC(field, horizon=5, dt=DT, lookahead=None, deadline_s=10.0)
    look = SafeMPC(field, horizon=5, dt=DT, deadline_s=10.0)  # the look-ahead's default: 2 s
    assert plain.lookahead is None and look.lookahead.horizon_s == 2.0
    changed, reached = 0, []
    for r in runs:
        eps = [episode(m, checker, st, r, np.random.default_rng(0)) for m in (plain, look)]
        changed += look.lookahead.changed
        assert eps[1].collided_steps <= eps[0].collided_steps
        assert eps[1].max_speed <= 2.0 + 1e-9
        reached.append(eps[1].reached_at is not None)
    assert reached[:2] == [True, True] and changed > 0
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(InvalidInputError, match="lookahead must be a finite number > 0"):
            SafeMPC(field, horizon=3, lookahead=bad)


def _square_and_wall(st, side=0.3, speed=0.8):
    square = st.sensor.points(
        MovingObstacle(np.array([side, side]), np.array([4.5, 1.5]), np.array([0.0, -speed])).at(0.0),
        np.random.default_rng(0),
    )
    wall = np.stack([np.full(20, -1.5), np.linspace(-2, 2, 20)], 1).astype(np.float32)
    return [(wall, np.array([1e-31, 0.0])), (square, np.array([0.0, -speed]))]


def _brute_phi(field, look, X, seen):
    """Every state of ``X (C, T, n)`` asked alone against the clouds as predicted at its time."""

    def at(t):
        return np.concatenate([c + np.float32(t) * np.asarray(v, np.float32) for c, v in seen])

    return np.array(
        [
            [
                float(
                    field.query(X[c, j][None].astype(np.float32), at(t), grad=False, max_distance=look.tau).distance[0]
                )
                for j, t in enumerate(look.times)
            ]
            for c in range(len(X))
        ]
    )


def _candidates(look, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """The straight line, standing still, a wait and 12 seeded detours from planar2's q = 0 towards (0.6, 0):
    ``X (15, T, 2)`` at the look-ahead's sample times and their velocities ``u (15, 2)``."""
    q, goal = np.zeros(2), np.array([0.6, 0.0])
    u = np.concatenate([np.zeros((3, 2)), np.random.default_rng(seed).uniform(-1, 1, (12, 2)) * look.u_max])
    detour = np.concatenate([[0.0, 2.0, 1.0], np.random.default_rng(seed + 1).uniform(0, 2, 12)])
    return look._paths(q, goal, u, detour, look.times), u


def test_survival_matches_every_state_asked_against_its_own_cloud(planar_setup):
    """The pruned, time-ordered asking (``_survival``) against a brute force: every candidate state asked
    alone against the clouds as predicted at its time. The samples each candidate keeps clear agree, and
    its smallest phi up to and including its first contact, where the network was asked; a contact the
    spheres decided (NaN) is one the brute force puts below 0, and ``_worst_at_contact`` gives its value
    (a still wall beside the moving square: both kinds of cloud in one query)."""
    field, _, st, _ = planar_setup
    look = _lookahead(field)
    X, u = _candidates(look, 3)
    seen = _square_and_wall(st)
    clouds = PredictedClouds(field.robot, seen)
    clear, worst = _finish(look._survival(X, clouds))
    T = len(look.times)
    phi = _brute_phi(field, look, X, seen)
    hit = phi < look.gamma
    expected = np.where(hit.any(1), hit.argmax(1), T)
    assert np.array_equal(clear, expected)
    assert 0 < (clear < T).sum() < len(u)  # some candidates meet the square, some do not: both paths covered
    upto = np.array([phi[c, : min(clear[c] + 1, T)].min() for c in range(len(u))])
    held = np.isnan(worst)
    assert held.any() and (~held).any()  # contacts decided both ways
    np.testing.assert_allclose(worst[~held], upto[~held], atol=1e-6)
    assert np.all(upto[held] < 0.0)
    filled = look._worst_at_contact(X, clear, worst, np.arange(len(u)), clouds)
    np.testing.assert_allclose(filled, upto, atol=1e-6)


def test_states_clear_of_every_cloud_are_asked_of_the_self_term_alone(planar_setup):
    """The shortcut of ``_survival``: a state whose moving spheres have no point within ``r_s + gamma
    lip_s`` is asked without the clouds; the answers are those of asking every state with its clouds
    (``_clear`` None), and the shortcut is taken for most samples."""
    field, _, st, _ = planar_setup
    look = _lookahead(field)
    X, _ = _candidates(look, 5)
    seen = _square_and_wall(st)
    asked = []
    phi = look._phi
    look._phi = lambda states, points: (asked.append((len(states), len(points))), phi(states, points))[1]
    fast = _finish(look._survival(X, PredictedClouds(field.robot, seen)))
    alone = sum(n for n, pts in asked if pts == 0)
    assert alone > sum(n for n, pts in asked if pts > 0)
    look._clear = None
    asked.clear()
    slow = _finish(look._survival(X, PredictedClouds(field.robot, seen)))
    assert all(pts > 0 for _, pts in asked)
    assert np.array_equal(fast[0], slow[0])
    np.testing.assert_array_equal(fast[1], slow[1])


def _choice_over_every_candidate(field, look, q, goal, seen):
    """The look-ahead's rule (module doc) with every candidate asked at every sample by brute force:
    ``None`` where the straight line or standing still is safe, else the detour ``(u, seconds)``."""
    n, C, rng = len(q), look.candidates, look._rng
    u = np.concatenate([np.zeros((3, n)), rng.uniform(-1, 1, (C, n)) * look.u_max])
    detour = np.concatenate([[0.0, look.horizon_s, look.horizon_s / 2], rng.uniform(0, look.horizon_s, C)])
    if look._held is not None:
        u, detour = np.vstack([u, look._held[0]]), np.append(detour, max(look._held[1], 0.0))
    X = look._paths(q, goal, u, detour, look.times)
    phi = _brute_phi(field, look, X, seen)
    T = len(look.times)
    hit = phi < look.gamma
    clear = np.where(hit.any(1), hit.argmax(1), T)
    worst = np.array([phi[c, : min(clear[c] + 1, T)].min() for c in range(len(u))])
    safe = clear == T
    if safe[0] or safe[1]:
        return None
    arrival = detour + np.max(np.abs(goal - look._turns(q, u, detour)) / look.u_max, axis=1)
    i = int(np.argmin(np.where(safe, arrival, np.inf))) if safe.any() else int(np.lexsort((-worst, -clear))[0])
    return u[i], float(detour[i])


@pytest.mark.parametrize("case", ["blocked", "cornered", "clear", "still"])
def test_the_staged_choice_is_the_choice_over_every_candidate(planar_setup, case):
    """``_choose`` asks the straight line and standing still first, the detours only where both meet the
    obstacle, skips the states the spheres decide, and where nothing moves asks the state now once; its
    answer is the rule's over every candidate asked by brute force: a square coming at the arm (a detour
    chosen), the square at 6.4 m/s with six random candidates (none safe: the one meeting it last,
    among five that meet it at the first sample, ranked by their phi there, asked afterwards where the
    spheres decided the contact), a square far away (kept), and a still wall (kept by standing still)."""
    field, _, st, _ = planar_setup
    look = _lookahead(field)
    q, goal = np.zeros(2), np.array([0.6, 0.0])
    seen = _square_and_wall(st)
    if case == "cornered":
        look.candidates = 6
        seen = _square_and_wall(st, side=0.3, speed=6.4)
    elif case == "clear":
        seen = [(c + np.float32([0.0, 40.0]), v) for c, v in seen]
    elif case == "still":
        seen = [(seen[0][0], np.zeros(2))]
    brute = Lookahead(
        field,
        look.dt,
        look.H,
        look.lower,
        look.upper,
        look.u_max,
        look.gamma,
        look.horizon_s,
        candidates=look.candidates,
    )
    expected = _choice_over_every_candidate(field, brute, q, goal, seen)
    got = _finish(look._choose(q, goal, seen))
    if case in ("clear", "still"):
        assert expected is None and got is None and look.last.kept
        assert look.last.motion == ("still" if case == "still" else "straight")
        return
    assert expected is not None and got is not None and not look.last.kept
    np.testing.assert_array_equal(got[0], expected[0])
    assert got[1] == expected[1]
    assert look.last.safe == (case == "blocked")


def test_a_choice_past_its_time_goes_on_in_the_next_steps(planar_setup):
    """A choice whose time is up pauses (the reference as held meanwhile), goes on in the next step, and
    ends with the same detour as a choice never paused, applied for what is left of it."""
    field, _, st, _ = planar_setup
    q, goal = np.zeros(2), np.array([0.6, 0.0])
    ref = np.tile(goal, (5, 1))
    square = MovingObstacle(np.array([0.3, 0.3]), np.array([4.5, 1.5]), np.array([0.0, -0.8]))
    frames = [st.sensor.points(square.at(k * DT), np.random.default_rng(k)) for k in range(14)]
    free, paused = _lookahead(field), _lookahead(field)
    for k in range(10):  # the first choice (step 0) with the square's motion unknown, then steps to 9
        free.reference(q, ref, [None, frames[k]])
        paused.reference(q, ref, [None, frames[k]])
    free.reference(q, ref, [None, frames[10]])  # step 10: a detour chosen
    assert not free.last.kept
    out = paused.reference(q, ref, [None, frames[10]], until=0.0)  # its time already up: paused
    assert paused.deferred_now and paused.deferred == 1 and out is ref and paused._pending is not None
    out = paused.reference(q, ref, [None, frames[11]])  # goes on, and ends
    assert not paused.deferred_now and paused._pending is None and not paused.last.kept
    np.testing.assert_array_equal(paused._held[0], free._held[0])
    assert paused._held[1] == pytest.approx(free._held[1] - DT)  # one step late: a step less of the detour
