"""The viewer in a real browser: ``cssdf view`` in a subprocess on a free port, loaded by headless Chromium
(software WebGL), the scene tree read from the page and each of robot, cloud and trajectory shown drawn by
the pixels that change when the page hides it; the same for the offline recording opened from disk and an
MPC replay; Ctrl-C stops the server and frees its port.

Skips where no Chromium is installed (``make test`` installs Debian's where it may apt-get). With
``CSSDF_VIEWER_SHOTS=DIR`` the screenshots are also written to DIR (docs/images holds the committed ones:
``CSSDF_VIEWER_SHOTS=docs/images pytest tests/viewer/test_browser.py -m "slow or not slow"``).
"""

import io
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("viser")

import cssdf  # noqa: E402
from cssdf.planning.trajectory_file import read_trajectory, write_trajectory  # noqa: E402
from cssdf.viewer import MPCEpisode, Viewer  # noqa: E402
from cssdf.viewer.browser import HeadlessChromium, find_chromium  # noqa: E402

pytestmark = pytest.mark.skipif(
    find_chromium() is None,
    reason="no Chromium: install Debian's chromium (make test does where it may apt-get) or set CSSDF_CHROMIUM",
)
ROOT = Path(__file__).resolve().parents[2]
SHOTS = os.environ.get("CSSDF_VIEWER_SHOTS")
PROBLEM = 2  # robometrics-demo: a goal inside the bookshelf
WINDOW = (1000, 640)  # CSS pixels: software rendering's cost grows with them
# the scene tree's own per-node override (what its eye toggle sets), read by the renderer every frame
HIDE = (
    "(() => {{ const node = window.__viserSceneTree.getState()[{name}]; node.overrideVisibility = {visible}; "
    "window.__viserMutable.requestRender(); return true; }})()"
)


# the recording's playback bar: its slider's value, the playback time (s)
PLAYBACK_TIME = "Number(document.querySelectorAll('input[type=hidden]')[0].value)"


def _pixels(png: bytes) -> np.ndarray:
    from matplotlib import pyplot as plt

    return plt.imread(io.BytesIO(png), format="png")[..., :3]


def _drawn(browser: HeadlessChromium, name: str, patience: float = 6.0) -> int:
    """Pixels of the page that change when the node ``name`` is hidden (0 if none change within
    ``patience`` s: software rendering may take a few frames to show the change)."""
    shown = _pixels(browser.screenshot())
    browser.evaluate(HIDE.format(name=json.dumps(name), visible="false"))
    changed, t0 = 0, time.monotonic()
    while not changed and time.monotonic() - t0 < patience:
        time.sleep(0.3)
        changed = int((np.abs(shown - _pixels(browser.screenshot())).sum(-1) > 0.05).sum())
    browser.evaluate(HIDE.format(name=json.dumps(name), visible="true"))
    time.sleep(0.4)
    return changed


def _until(check, patience: float = 6.0) -> bool:
    """``check()`` true within ``patience`` s, asked every 0.3 s."""
    t0 = time.monotonic()
    while not check():
        if time.monotonic() - t0 > patience:
            return False
        time.sleep(0.3)
    return True


def _shot(browser: HeadlessChromium, name: str) -> None:
    if SHOTS:
        browser.screenshot(Path(SHOTS) / name)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def bookshelf():
    """The Panda's robometrics-demo bookshelf problem, planned (safe-opt), and its cloud at 3 cm."""
    field = cssdf.load_field("panda")
    p = cssdf.load_problems("robometrics-demo")[PROBLEM]
    d = np.asarray(cssdf.ExactChecker(field.robot).min_distance(p.goals, p.scene))
    cloud = p.scene.point_cloud(0.03)
    r = cssdf.plan(field, p.start, p.goals[int(np.argmax(d))], cloud, scene=p.scene, seed=0)
    assert r.success
    return field, p, cloud, r


def test_cssdf_view_serves_a_plan_the_browser_draws_and_ctrl_c_stops_it(tmp_path, bookshelf):
    field, _, _, r = bookshelf
    traj = write_trajectory(
        tmp_path / "plan.json", field.robot, r, {"problem": "robometrics-demo", "index": PROBLEM, "spacing": 0.03}
    )
    port = _free_port()
    cmd = [sys.executable, "-m", "cssdf.cli", "view", "panda", "--plan", str(traj), "--time", "0.6"]
    cmd += ["--port", str(port)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
    lines: list[str] = []
    ready = threading.Event()

    def read() -> None:
        for line in proc.stdout:
            lines.append(line)
            if "Ctrl-C stops" in line:
                ready.set()

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        assert ready.wait(180), "".join(lines)
        assert any(f"serving panda on http://127.0.0.1:{port}" in x for x in lines), "".join(lines)
        with HeadlessChromium(*WINDOW) as browser:
            browser.open(f"http://127.0.0.1:{port}")
            browser.wait_for_scene(("/robot/panda_hand_0", "/cloud", "/trajectory/path"))
            names = browser.scene_names()
            assert any(n.startswith("/scene/") and "stand" in n for n in names)  # the cell the plan was made in
            assert sum(n.startswith("/robot/panda_link") for n in names) == 8
            assert {"/trajectory/waypoints", "/deciding_point", "/spheres"} <= set(names)
            page = browser.evaluate("document.body.innerText")
            assert "verified collision-free" in page and "field d(C, q)" in page and "time (s)" in page
            _shot(browser, "viewer_plan.png")
            assert _drawn(browser, "/robot") > 500
            assert _drawn(browser, "/cloud") > 2000
            assert _drawn(browser, "/trajectory") > 30
            assert _drawn(browser, "/spheres", patience=2.0) == 0  # the measure's control: hidden by default
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=60)
        reader.join(timeout=10)
        assert proc.returncode == 0 and any("stopped (Ctrl-C)" in x for x in lines), "".join(lines)
        with socket.socket() as s:  # no server listens there now (closed connections may linger in TIME_WAIT)
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            s.bind(("127.0.0.1", port))
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def test_the_cloud_coloured_by_distance_and_the_offline_recording(tmp_path, bookshelf):
    field, p, cloud, r = bookshelf
    traj = read_trajectory(
        write_trajectory(tmp_path / "plan.json", field.robot, r, {"problem": "robometrics-demo", "index": PROBLEM}),
        field.robot,
    )
    with HeadlessChromium(*WINDOW) as browser:
        with Viewer(field, scene=p.scene, cloud=cloud, q=r.waypoints[-1], port=_free_port(), verbose=False) as v:
            readout = v.set_configuration(r.waypoints[-1])
            assert (readout.point_distance < 0.1).sum() > 0  # the goal sits in the shelf: some points are red
            browser.open(v.url)
            browser.wait_for_scene(("/robot/panda_hand_0", "/cloud", "/deciding_point"))

            def red() -> bool:
                img = _pixels(browser.screenshot())
                return ((img[..., 0] > 0.6) & (img[..., 1] < 0.35) & (img[..., 2] < 0.35)).sum() > 20

            assert _until(red), "no point drawn red near the gripper"
            _shot(browser, "viewer_field.png")
            assert _drawn(browser, "/cloud") > 2000
            browser.open("about:blank")  # a connected page would render every recorded frame as it is made
            v.show_trajectory(traj)
            html = v.save_html(tmp_path / "recording.html")
        browser.open(html.as_uri())  # from disk: the server has stopped
        browser.wait_for_scene(("/robot/panda_hand_0", "/cloud", "/trajectory/path"))
        assert "Connected" not in browser.evaluate("document.body.innerText")
        browser.wait_for(f"{PLAYBACK_TIME} > 0.05", timeout=30)  # it plays the plan back in time
        browser.toggle_playback()  # paused: what changes from here is what the page hides
        last = [browser.evaluate(PLAYBACK_TIME)]

        def still() -> bool:
            now = browser.evaluate(PLAYBACK_TIME)
            same, last[0] = now == last[0], now
            return same

        assert _until(still) and last[0] > 0
        assert _drawn(browser, "/robot") > 500
        assert _drawn(browser, "/cloud") > 2000
        assert _drawn(browser, "/trajectory") > 30


def _episode_drawn(episode: MPCEpisode, step: int, shot: str) -> None:
    with Viewer(cssdf.load_field(episode.robot), cloud=episode.static_points, port=_free_port(), verbose=False) as v:
        v.show_episode(episode)
        v.at_step(step)
        with HeadlessChromium(*WINDOW) as browser:
            browser.open(v.url)
            browser.wait_for_scene(("/robot", "/mpc/seen", "/mpc/box"))
            page = browser.evaluate("document.body.innerText")
            assert "the barrier over time" in page and f"H = {episode.horizon}" in page
            _shot(browser, shot)
            assert _drawn(browser, "/robot") > 300
            assert _drawn(browser, "/mpc/seen") > 20


def test_an_mpc_replay_is_drawn():
    log = ROOT / "results" / "mpc_planar2_c" / "mpc_planar2.jsonl"
    ep = MPCEpisode.from_log(log, horizon=10, run=0)
    _episode_drawn(ep, _closest(ep), "viewer_mpc_planar2.png")


def _closest(ep: MPCEpisode) -> int:
    """The step at which the field at the measured state is least while the box is in sight."""
    present = np.flatnonzero(np.isfinite(ep.boxes[:, 0, 0]))
    return int(present[np.argmin(ep.phi[present])])


@pytest.mark.slow
def test_a_panda_mpc_replay_is_drawn():
    log = ROOT / "results" / "mpc_panda_c" / "mpc_panda.jsonl"
    ep = MPCEpisode.from_log(log, horizon=10, run=0)
    _episode_drawn(ep, _closest(ep), "viewer_mpc.png")
