"""Closed-loop runs: tracking alone collides with the moving obstacle (the runs are drawn so), the safe
MPC removes most of that, and the judge sees collisions between steps."""

import numpy as np

import cssdf
from cssdf.control import SafeMPC
from cssdf.control.mpc import MPCInfo
from cssdf.control.simulate import MovingObstacle, Sensor, _collides, run_episode, skip_episode
from cssdf.experiments.mpc import DT, episode
from cssdf.scenes.primitives import Box, Pose
from cssdf.scenes.scene import Scene


class Tracker:
    """Goal tracking at the velocity limit, blind to obstacles."""

    def __init__(self, u_max):
        self.u_max = u_max
        self.last_info = MPCInfo()

    def reset(self):
        self.last_info = MPCInfo()

    def step(self, q, goal, points):
        return np.clip((goal - q) / DT, -self.u_max, self.u_max)


def test_tracking_collides_and_the_safe_mpc_mostly_does_not(planar_setup):
    """Every drawn run collides under blind tracking; the safe MPC removes most of it (not all: the
    measured collision rates are in results/mpc_planar2.md) and stays within the velocity limits.

    Input: the three planar2 runs ``planar_setup`` draws (seed 5, the square moving across the arm's
    motion), 500 steps of DT each; blind tracking at the 2 rad/s limit vs SafeMPC(horizon=5, dt=DT), the
    sensor's noise seeded 0. Outcome (collided steps per run), measured: blind 9, 12, 20; safe 0, 1, 0 or
    0, 2, 0 by the CPU (the network's machine code follows the CPU, and a closed loop turns its last-bit
    differences into a different step; the blind runs use no network). Asserted: at most 2 of the 41
    blind collided steps left, and fewer in every run."""
    field, checker, st, runs = planar_setup
    blind_steps, safe_steps = [], []
    for r in runs:
        blind = episode(Tracker(np.full(2, 2.0)), checker, st, r, np.random.default_rng(0), separate=False)
        mpc = SafeMPC(field, horizon=5, dt=DT, deadline_s=10.0)  # no cut: the outcome does not depend on the load
        safe = episode(mpc, checker, st, r, np.random.default_rng(0), separate=False)
        assert blind.steps == safe.steps == 500
        assert safe.max_speed <= 2.0 + 1e-9
        blind_steps.append(blind.collided_steps)
        safe_steps.append(safe.collided_steps)
    assert blind_steps == [9, 12, 20]
    assert sum(safe_steps) <= 2
    assert all(s < b for s, b in zip(safe_steps, blind_steps))


def test_collisions_between_steps_are_found():
    robot = cssdf.load_robot("planar2")
    checker = cssdf.ExactChecker(robot)
    from cssdf.scenes.primitives import Rectangle

    tip0 = np.asarray(robot.spheres(np.zeros(2, np.float32)))[-1, :2]
    obs = MovingObstacle(np.array([0.2, 0.2]), tip0, np.zeros(2))
    # a step from -0.2 to +0.2 rad sweeps the tip through the obstacle; both ends are clear of it
    a, b = np.array([-0.2, 0.0]), np.array([0.2, 0.0])
    one = Scene((Rectangle(tip0, np.array([0.2, 0.2])),), 2)
    assert not checker.scene_collision(np.stack([a, b]), one).any()
    assert _collides(checker, a, b, obs, Scene((), 2), 0.0, DT)


def test_depth_camera_sees_the_near_faces_with_noise():
    box = Box(np.array([0.2, 0.2, 0.2]), Pose(position=np.array([1.0, 0.0, 0.5])))
    rng = np.random.default_rng(0)
    full = Sensor(0.02).points(box, rng)
    seen = Sensor(0.02, camera=np.array([3.0, 0.0, 0.5])).points(box, rng)
    assert 0 < len(seen) < 0.6 * len(full)
    assert np.all(seen[:, 0] >= 0.9 - 1e-9)  # nothing from the far face
    counts = {
        len(Sensor(0.02, camera=np.array([3.0, 0.0, 0.5]), noise=0.003, dropout=0.3).points(box, rng)) for _ in range(5)
    }
    assert len(counts) > 1  # the count changes from frame to frame


def test_depth_camera_with_its_hidden_space_filled_reaches_the_far_face():
    box = Box(np.array([0.2, 0.2, 0.2]), Pose(position=np.array([1.0, 0.0, 0.5])))
    camera = np.array([3.0, 0.0, 0.5])
    rng = np.random.default_rng(0)
    seen = Sensor(0.02, camera=camera).points(box, rng)
    filled = Sensor(0.02, camera=camera, shadow=0.25, shadow_step=0.04).points(box, rng)
    np.testing.assert_array_equal(filled[: len(seen)], seen)
    assert len(seen) < len(filled) < 5 * len(seen)
    assert filled[:, 0].min() < 0.9 + 0.02  # a filled point at the face the camera cannot see


def test_skip_episode_draws_what_a_run_draws(planar_setup):
    """A job's runs share one generator; ``skip_episode`` leaves it where the run would have, so a later
    run replays alone with the noise it had in the job (experiments/mpc.py ``only``)."""
    field, checker, st, runs = planar_setup
    sensor = Sensor(0.05, noise=0.003, dropout=0.3)
    r = runs[0]
    a, b = np.random.default_rng(3), np.random.default_rng(3)
    run_episode(
        Tracker(np.full(2, 2.0)), checker, r.start, r.goal, r.obstacle, sensor, st.static, st.static_points, 0.5, DT, a
    )
    skip_episode(r.obstacle, sensor, 0.5, DT, b)
    assert a.bit_generator.state == b.bit_generator.state
    assert a.random() == b.random()
    # the shadow fill draws nothing: a 3-D camera's frame with and without it leaves the generator alike
    box = Box(np.array([0.1, 0.1, 0.3]), Pose(position=np.array([0.6, 0.0, 0.5])))
    cam = np.array([-0.6, 0.0, 1.3])
    c, d = np.random.default_rng(4), np.random.default_rng(4)
    Sensor(0.02, cam, 0.003, 0.3, 0.1, 0.02).points(box, c)
    Sensor(0.02, cam, 0.003, 0.3).points(box, d)
    assert c.bit_generator.state == d.bit_generator.state
