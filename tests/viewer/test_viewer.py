"""The viewer without a browser: what it puts in the scene, its readout, a plan's scrubber, an episode's
steps, the offline recording, and its typed errors (bad cloud, another robot's files, a port in use)."""

import socket

import numpy as np
import pytest

pytest.importorskip("viser")

import cssdf  # noqa: E402
from cssdf.errors import (  # noqa: E402
    InvalidInputError,
    PointDimensionError,
    RobotMismatchError,
    UnknownBenchmarkError,
    UnknownRobotError,
)
from cssdf.planning.trajectory_file import trajectory_of  # noqa: E402
from cssdf.scenes.primitives import Circle  # noqa: E402
from cssdf.viewer import MPCEpisode, Viewer  # noqa: E402

PORT = 8711


@pytest.fixture(scope="module")
def field():
    return cssdf.load_field("planar2")


def _names(v: Viewer) -> set:
    return set(v.server.scene._handle_from_node_name)


def test_the_scene_holds_robot_spheres_obstacles_cloud_and_readout(field):
    scene = cssdf.Scene((Circle(np.array([3.5, 2.0]), 0.5, "post"),), 2, "one post")
    cloud = scene.point_cloud(0.1)
    with Viewer(field, scene=scene, cloud=cloud, q=np.array([0.5, 0.2]), port=PORT, verbose=False) as v:
        names = _names(v)
        assert {"/cloud", "/spheres", "/scene/post_0", "/deciding_point"} <= names
        assert sum(n.startswith("/robot/") for n in names) == field.robot.num_spheres
        r = v.set_configuration(np.array([0.6, 0.1]))
        assert r.distance == pytest.approx(float(field.query(np.array([0.6, 0.1]), cloud).distance))
        assert [s.value for s in v._sliders] == pytest.approx([0.6, 0.1])
        assert "field d(C, q)" in v._panel.content and "self term" in v._panel.content
        with pytest.raises(InvalidInputError):
            v.set_configuration(np.array([0.1, np.nan]))


def test_a_plan_plays_back_and_records_offline(tmp_path, field):
    r = cssdf.plan(field, np.array([-0.5, 0.0]), np.array([0.8, 0.9]), None, method="sampling", seed=0)
    traj = trajectory_of(field.robot, r)
    with Viewer(field, port=PORT, verbose=False) as v:
        v.show_trajectory(traj)
        assert {"/trajectory/path", "/trajectory/waypoints"} <= _names(v)
        v.at_time(traj.times[-1] / 2)
        mid = v.q.copy()
        assert not np.allclose(mid, traj.waypoints[0]) and not np.allclose(mid, traj.waypoints[-1])
        v.at_time(1e9)  # clamped to the end
        np.testing.assert_allclose(v.q, traj.waypoints[-1])
        html = v.save_html(tmp_path / "plan.html").read_text()
        assert "__VISER_EMBED_DATA__" in html and html.rstrip().endswith("</html>")
        np.testing.assert_allclose(v.q, traj.waypoints[-1])  # the recording leaves the shown time as it was
        with pytest.raises(InvalidInputError, match="show_trajectory takes a TrajectoryFile"):
            v.show_trajectory(r)


def test_an_episode_steps(field):
    k = 4
    ep = MPCEpisode(
        robot="planar2",
        dt=0.01,
        horizon=1,
        states=np.linspace([0.0, 0.0], [0.5, 0.5], k + 1),
        goal=np.array([0.5, 0.5]),
        seen=[np.array([[3.0, 3.0], [3.1, 3.0]], np.float32)] * k,
        static_points=np.zeros((0, 2), np.float32),
        boxes=np.tile(np.array([[3.05, 3.0], [0.3, 0.3]]), (k, 1, 1)),
        active_rows=np.array([0, 1, 2, 0]),
        phi=np.full(k, 0.2),
        collided=np.zeros(k, bool),
    )
    with Viewer(field, port=PORT, verbose=False) as v:
        v.show_episode(ep)
        assert {"/mpc/seen", "/mpc/box"} <= _names(v)
        v.at_step(2)
        np.testing.assert_allclose(v.q, ep.states[2])  # what step 2 measured (its seen points, box and phi)
        assert "t = 0.02 s" in v._step_text.content
        v.at_step(99)  # clamped to the last step
        np.testing.assert_allclose(v.q, ep.states[k - 1])
        with pytest.raises(InvalidInputError, match="step number"):
            v.at_step(1.5)
        with pytest.raises(RobotMismatchError, match="episode is of robot 'panda'"):
            v.show_episode(MPCEpisode(**{**ep.__dict__, "robot": "panda"}))


def test_bad_input(field, panda):
    with pytest.raises(PointDimensionError, match=r"shape \(N, 2\)"):
        Viewer(field, cloud=np.zeros((5, 3)), port=PORT, verbose=False)
    with pytest.raises(InvalidInputError, match="NaN or inf"):
        Viewer(field, cloud=np.array([[0.0, np.nan]]), port=PORT, verbose=False)
    with pytest.raises(RobotMismatchError, match="3-D"):
        Viewer(field, scene=cssdf.Scene.benchmark("cage"), port=PORT, verbose=False)
    with pytest.raises(InvalidInputError, match="DistanceField or a Robot"):
        Viewer("planar2", port=PORT, verbose=False)
    with pytest.raises(UnknownRobotError, match="planar2"):
        cssdf.view("no-such-robot")
    r = cssdf.plan(field, np.array([-0.5, 0.0]), np.array([0.8, 0.9]), None, method="sampling", seed=0)
    with Viewer(panda, port=PORT, verbose=False) as v, pytest.raises(RobotMismatchError, match="'planar2'"):
        v.show_trajectory(trajectory_of(field.robot, r))


def test_a_port_in_use_gives_the_next_free_one_and_says_so(capsys, field):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        taken = s.getsockname()[1]
        with Viewer(field.robot, port=taken) as v:
            assert v.port != taken and v.url.endswith(f":{v.port}")
        out = capsys.readouterr().out
        assert f"on {v.url} (port {taken} is in use)" in out


def test_the_cli_names_what_it_does_not_know(capsys, tmp_path):
    from cssdf.cli import main

    with pytest.raises(UnknownBenchmarkError):
        cssdf.Scene.benchmark("no_such_scene")
    assert main(["view", "planar2", "--scene", "no_such_scene", "--record", str(tmp_path / "x.html")]) == 2
    assert "unknown benchmark scene 'no_such_scene'; shipped: bookshelf_small" in capsys.readouterr().err
    assert main(["view", "nobody"]) == 2
    assert "unknown robot 'nobody': valid names are panda, planar2, ur5" in capsys.readouterr().err
    assert main(["view", "planar2", "--port", "0", "--record", str(tmp_path / "x.html")]) == 2
    assert "--port must be 1 .. 65535" in capsys.readouterr().err
    assert main(["view", "planar2", "--time", "1.0", "--record", str(tmp_path / "x.html")]) == 2
    assert "--time goes with --plan" in capsys.readouterr().err
    assert not (tmp_path / "x.html").exists()


def test_play_runs_the_plan_to_its_end_and_close_stops_it(field):
    import time

    r = cssdf.plan(field, np.array([-0.5, 0.0]), np.array([0.8, 0.9]), None, method="sampling", seed=0)
    traj = trajectory_of(field.robot, r)
    with Viewer(field, port=PORT, verbose=False) as v:
        v.show_trajectory(traj)
        v._toggle_play()
        t0 = time.monotonic()
        while v._playing.is_set() and time.monotonic() - t0 < traj.times[-1] + 10:
            time.sleep(0.05)
        assert not v._playing.is_set()
        assert v._time.value > traj.times[-1] - 0.06  # within one frame of the end
        v.at_time(0.0)
        v._toggle_play()
    assert not v._playing.is_set() and v.server is None
