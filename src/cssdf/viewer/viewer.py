"""``cssdf.view`` / ``cssdf view``: a robot, its field, a scene and a cloud in the browser (viser).

What is drawn (scene-tree names): ``/robot/<geometry>`` the collision meshes (viewer/meshes.py),
``/spheres`` the sphere model (toggled), ``/scene/<obstacle>`` the primitives, ``/cloud`` the cloud
coloured by the field's per-point distance at the current configuration (eq. 3; viewer/readout.py),
``/deciding_point`` and ``/gradient`` (the point that decides eq. 4, and the workspace motion of the sphere
nearest it when q moves up the field's gradient). A plan adds ``/trajectory/path`` (the tool frame's
path) and ``/trajectory/waypoints``, a time scrubber and its clearance plot; an MPC episode adds
``/mpc/seen`` (the camera's points at the step), ``/mpc/box`` (the true obstacle), a step
scrubber and the active rows over time. A 2-DoF robot is drawn in the z = 0 plane, and its panel shows the
C-space slice (viewer/cspace.py).

``save_html`` writes the scene as one self-contained HTML file that opens from disk, without a server
(viser's serialised playback); with a plan or an episode shown it plays it back in time.
"""

from __future__ import annotations

import contextlib
import io
import threading
import time
from pathlib import Path

import numpy as np

from .._arrays import joint_vector
from .._io import atomic_write_text
from ..errors import InvalidInputError, NonFiniteInputError, PointDimensionError, RobotMismatchError
from ..field.distance_field import DistanceField
from ..planning.trajectory_file import TrajectoryFile
from ..robots.robot import Robot
from ..scenes.primitives import Box, Circle, Cylinder, Rectangle, Sphere
from ..scenes.scene import Scene
from ..scenes.voxel import voxel_downsample
from ._deps import require
from .cspace import cspace_slice, slice_image
from .episode import MPCEpisode
from .meshes import mesh_poses, robot_meshes
from .readout import DISTANCE_RANGE, FieldReadout, distance_colors, field_readout, nearest_limit

MAX_POINTS_SHOWN = 40_000  # a larger cloud is drawn voxel-downsampled (the field still sees all of it)
PLAYBACK_FPS = 20  # frames a second of a recording's playback
MPC_EVERY = 5  # an MPC episode is recorded every MPC_EVERY steps (20 Hz at dt = 0.01 s)
ROBOT_COLOR = (200, 205, 215)
SPHERE_COLOR = (70, 130, 230)
OBSTACLE_COLOR = (150, 120, 90)


def _wxyz(R: np.ndarray) -> np.ndarray:
    return require("viser.transforms").SO3.from_matrix(R).wxyz


def _lift(points: np.ndarray) -> np.ndarray:
    """``(N, 2 | 3)`` -> ``(N, 3)`` float32 (2-D in the z = 0 plane)."""
    p = np.asarray(points, np.float32)
    return np.concatenate([p, np.zeros((len(p), 1), np.float32)], 1) if p.shape[1] == 2 else p


def _shown(points: np.ndarray) -> np.ndarray:
    """At most about ``MAX_POINTS_SHOWN`` of ``points`` (voxel-downsampled, the voxel doubled until it fits)."""
    if len(points) <= MAX_POINTS_SHOWN:
        return points
    ext = float(np.max(points.max(0) - points.min(0)))
    size = ext / 400.0
    out = voxel_downsample(points, size)
    while len(out) > MAX_POINTS_SHOWN:
        size *= 1.5
        out = voxel_downsample(points, size)
    return out


class Viewer:
    """A viser server showing ``target`` (a ``DistanceField``, or a ``Robot`` alone: no field readout),
    ``scene`` (a ``Scene``) and ``cloud (N, dim)`` at ``q (dof,)`` (default: home). ``port``: the first
    one tried; a port in use gives the next free one (``port`` and ``url`` say which, printed with
    ``verbose``). Use ``show_trajectory`` / ``show_episode`` to add a plan or an MPC run, ``save_html`` for
    the offline recording, ``close`` (or ``with``) to stop the server."""

    def __init__(
        self,
        target: DistanceField | Robot,
        *,
        scene: Scene | None = None,
        cloud: np.ndarray | None = None,
        q: np.ndarray | None = None,
        host: str = "127.0.0.1",
        port: int = 8080,
        verbose: bool = True,
    ) -> None:
        viser = require("viser")
        if isinstance(target, DistanceField):
            self.field, self.robot = target, target.robot
        elif isinstance(target, Robot):
            self.field, self.robot = None, target
        else:
            raise InvalidInputError(f"view takes a DistanceField or a Robot, got {type(target).__name__}")
        if scene is not None and not isinstance(scene, Scene):
            raise InvalidInputError(f"scene must be a cssdf.Scene, got {type(scene).__name__}")
        dim = self.robot.workspace_dim
        if scene is not None and scene.dim != dim:
            raise RobotMismatchError(f"scene '{scene.name}' is {scene.dim}-D; robot '{self.robot.name}' is {dim}-D")
        self.scene = scene
        self.cloud = self._cloud(cloud)
        self._lock = threading.RLock()
        self._playing = threading.Event()  # the play button's thread runs while set
        self._player: threading.Thread | None = None
        self._local = threading.local()  # .syncing: this thread sets a slider itself (its callback ignores it)
        with contextlib.redirect_stdout(io.StringIO()):  # viser's own banner: the line below says the same
            self.server = viser.ViserServer(host=host, port=int(port), verbose=False)
        self.port = int(self.server.get_port())
        self.url = f"http://{host}:{self.port}"
        if verbose:
            moved = "" if self.port == int(port) else f" (port {port} is in use)"
            print(f"cssdf view: serving {self.robot.name} on {self.url}{moved}", flush=True)
        try:
            self._build(q)
        except BaseException:
            self.close()
            raise

    def _build(self, q) -> None:
        dim = self.robot.workspace_dim
        self.server.scene.set_up_direction("+z")
        self._camera()
        self._meshes = robot_meshes(self.robot)
        self._mesh_nodes = [
            self.server.scene.add_mesh_simple(
                f"/robot/{m.name}", m.vertices, m.faces, color=ROBOT_COLOR, flat_shading=False
            )
            for m in self._meshes
        ]
        unit = require("trimesh").creation.icosphere(subdivisions=2, radius=1.0)
        S = self.robot.num_spheres
        self._spheres = self.server.scene.add_batched_meshes_simple(
            "/spheres",
            np.asarray(unit.vertices, np.float32),
            np.asarray(unit.faces, np.int32),
            batched_wxyzs=np.tile([1.0, 0.0, 0.0, 0.0], (S, 1)),
            batched_positions=np.zeros((S, 3)),
            batched_scales=self.robot.sphere_radius.numpy().astype(np.float32),
            batched_colors=SPHERE_COLOR,
            opacity=0.45,
            visible=False,
        )
        self._add_scene()
        self._cloud_node = None
        if len(self.cloud):
            self._shown = _shown(self.cloud)
            self._shown_index = self._index_of(self._shown)
            self._cloud_node = self.server.scene.add_point_cloud(
                "/cloud",
                _lift(self._shown),
                colors=(120, 120, 120),
                point_size=0.009 if dim == 3 else 0.06,
                point_shape="circle",
            )
        self._decider = self.server.scene.add_icosphere(
            "/deciding_point", radius=0.02 if dim == 3 else 0.12, color=(255, 0, 180), visible=False
        )
        self._gradient = None
        self.trajectory: TrajectoryFile | None = None
        self.episode: MPCEpisode | None = None
        self._slice = cspace_slice(self.field, self.cloud) if self.field is not None and self.robot.dof == 2 else None
        self._path_q = None
        self._extra = np.zeros((0, self.robot.workspace_dim), np.float32)  # points the field sees, not coloured
        self._recording = False  # save_html is stepping through frames: the panel's slice is left as it is
        self._gui()
        self.q = self.robot.home.numpy().astype(np.float64)
        self.set_configuration(self.q if q is None else q)

    # ------------------------------------------------------------------ set-up
    def _cloud(self, cloud) -> np.ndarray:
        dim = self.robot.workspace_dim
        if cloud is None:
            return np.zeros((0, dim), np.float32)
        c = np.asarray(cloud, np.float32)
        if c.ndim != 2 or c.shape[1] != dim:
            raise PointDimensionError(f"cloud must have shape (N, {dim}) for robot '{self.robot.name}', got {c.shape}")
        keep = np.all(np.isfinite(c), 1)
        if not keep.all():
            raise InvalidInputError(f"cloud holds {int((~keep).sum())} rows with NaN or inf")
        return c

    def _index_of(self, shown: np.ndarray) -> np.ndarray:
        """For each shown point its row in the cloud (the shown points are rows of it)."""
        if len(shown) == len(self.cloud):
            return np.arange(len(self.cloud))
        from scipy.spatial import cKDTree  # scipy is a dependency; imported here for import time

        return cKDTree(self.cloud).query(shown)[1]

    def _camera(self) -> None:
        cam = self.server.initial_camera
        if self.robot.workspace_dim == 2:
            reach = float(np.abs(self.robot.workspace_bounds.numpy()).max())
            cam.position, cam.look_at = (0.0, -0.05 * reach, 2.2 * reach), (0.0, 0.0, 0.0)
        else:  # from the robot's side, looking between its shoulder and the obstacles
            look, distance = np.array([0.25, 0.0, 0.35]), 2.0
            if len(self.cloud):
                lo, hi = self.cloud.min(0), self.cloud.max(0)
                look = 0.5 * (np.array([0.0, 0.0, 0.4]) + 0.5 * (lo + hi))
                distance = max(1.6, 0.85 * float(np.linalg.norm(hi - lo)))
            view = np.array([-0.75, -0.55, 0.5])  # behind and beside the robot: it stands before the obstacles
            cam.position, cam.look_at = tuple(look + distance * view / np.linalg.norm(view)), tuple(look)

    def _add_scene(self) -> None:
        if self.scene is None:
            return
        sc = self.server.scene
        for k, o in enumerate(self.scene.obstacles):
            name = f"/scene/{o.name or 'obstacle'}_{k}"
            if isinstance(o, Box):
                sc.add_box(
                    name,
                    dimensions=tuple(o.size),
                    color=OBSTACLE_COLOR,
                    wxyz=_wxyz(o.pose.rotation),
                    position=o.pose.position,
                    opacity=0.55,
                )
            elif isinstance(o, Sphere):
                sc.add_icosphere(name, radius=o.radius, color=OBSTACLE_COLOR, position=o.pose.position, opacity=0.55)
            elif isinstance(o, Cylinder):
                sc.add_cylinder(
                    name,
                    radius=o.radius,
                    height=o.height,
                    color=OBSTACLE_COLOR,
                    wxyz=_wxyz(o.pose.rotation),
                    position=o.pose.position,
                    opacity=0.55,
                )
            elif isinstance(o, Circle):
                sc.add_cylinder(
                    name,
                    radius=o.radius,
                    height=0.05,
                    color=OBSTACLE_COLOR,
                    position=(*o.center, 0.0),
                    wxyz=(1.0, 0.0, 0.0, 0.0),
                )
            elif isinstance(o, Rectangle):
                c, s = np.cos(o.angle / 2), np.sin(o.angle / 2)
                sc.add_box(
                    name, dimensions=(*o.size, 0.05), color=OBSTACLE_COLOR, position=(*o.center, 0.0), wxyz=(c, 0, 0, s)
                )

    def _gui(self) -> None:
        gui = self.server.gui
        with gui.add_folder("Configuration"):
            self._sliders = []
            lo, hi = self.robot.lower.numpy(), self.robot.upper.numpy()
            home = self.robot.home.numpy()
            for j, name in enumerate(self.robot.joint_names):
                s = gui.add_slider(name, min=float(lo[j]), max=float(hi[j]), step=1e-3, initial_value=float(home[j]))
                s.on_update(self._slider_moved)
                self._sliders.append(s)
            self._sphere_box = gui.add_checkbox("sphere model", initial_value=False)
            self._sphere_box.on_update(lambda _: setattr(self._spheres, "visible", self._sphere_box.value))
        with gui.add_folder("Field"):
            self._panel = gui.add_markdown("")
            self._slice_image = None
            if self._slice is not None:
                self._slice_image = gui.add_image(slice_image(self._slice), label="C-space slice (eq. 4)")

    @property
    def _syncing(self) -> bool:
        return getattr(self._local, "syncing", False)

    def _slider_moved(self, _event) -> None:
        if self._syncing:
            return
        with self._lock:
            self.set_configuration(np.array([s.value for s in self._sliders]))

    # ------------------------------------------------------------------ the configuration
    def set_configuration(self, q) -> FieldReadout | None:
        """Pose the robot at ``q (dof,)`` and update the field's colours and panel; returns the readout
        (None without a field)."""
        q = joint_vector(q, self.robot.dof, "q")
        with self._lock:
            self.q = q
            self._pose(q)
            for s, v in zip(self._sliders, q):
                self._set_slider(s, float(np.clip(v, s.min, s.max)))
            if self.field is None:
                self._panel.content = self._limits_text(q)
                return None
            r = field_readout(self.field, q, self.cloud, self._extra)
            self._show_readout(q, r)
            return r

    def _pose(self, q: np.ndarray) -> None:
        T = mesh_poses(self.robot, self._meshes, q)
        for node, Tm in zip(self._mesh_nodes, T):
            node.position = Tm[:3, 3]
            node.wxyz = _wxyz(Tm[:3, :3])
        self._spheres.batched_positions = self._sphere_centres(q)

    def _sphere_centres(self, q: np.ndarray) -> np.ndarray:
        """``(S, 3)`` the sphere model's centres at ``q`` (2-D: in the z = 0 plane)."""
        s = np.asarray(self.robot.spheres(np.asarray(q, np.float64)))
        return _lift(s[:, : self.robot.workspace_dim]).astype(np.float64)

    def _limits_text(self, q: np.ndarray) -> str:
        margin, joint = nearest_limit(self.robot, q)
        return f"**joint limits**: {margin:.3f} rad from the nearest ({joint})"

    def _show_readout(self, q: np.ndarray, r: FieldReadout) -> None:
        if self._cloud_node is not None:
            self._cloud_node.colors = distance_colors(r.point_distance[self._shown_index])
        lines = [
            f"**field d(C, q)** (eq. 4): {r.distance:+.3f} rad "
            + ("(self-collision or a joint limit decides)" if r.index < 0 else f"(point {r.index} decides)"),
            f"**self term**: {r.self_term:+.3f} rad",
            f"**joint limits**: {r.limit_margin:.3f} rad from the nearest ({r.limit_joint})",
            "**gradient** (rad/rad): " + ", ".join(f"{g:+.2f}" for g in r.gradient),
            f"colours: eq. 3 per point, red at 0 to green at 0.5 rad; {r.asked} of {len(self.cloud)} points "
            "asked (the others are beyond 0.5 rad by the reach filter)",
        ]
        self._panel.content = "\n\n".join(lines)
        if r.index >= 0:
            both = self.cloud if not len(self._extra) else np.concatenate([self.cloud, self._extra])
            p = _lift(both[r.index][None])[0]
            self._decider.position = p
            self._decider.visible = True
            self._gradient_arrow(q, p, r.gradient)
        else:
            self._decider.visible = False
            if self._gradient is not None:
                self._gradient.visible = False
        if self._slice_image is not None:
            self._slice_image.image = slice_image(self._slice, q, self._path_q)

    def _gradient_arrow(self, q: np.ndarray, p: np.ndarray, g: np.ndarray) -> None:
        """An arrow from the sphere nearest the deciding point along its motion when q moves up the gradient."""
        c = self._sphere_centres(q)
        k = int(np.argmin(np.linalg.norm(c - p, axis=1) - self.robot.sphere_radius.numpy()))
        J = np.asarray(self.robot.sphere_jacobian(np.asarray(q, np.float64)[None]))[0, k]  # (dim, dof)
        v = J @ g
        v = _lift(v[None])[0] if len(v) == 2 else v
        n = float(np.linalg.norm(v))
        if n < 1e-9:
            if self._gradient is not None:
                self._gradient.visible = False
            return
        length = 0.15 if self.robot.workspace_dim == 3 else 1.0
        seg = np.stack([c[k], c[k] + length * v / n])[None]
        if self._gradient is not None:
            self._gradient.remove()
        width = 0.006 if self.robot.workspace_dim == 3 else 0.04
        self._gradient = self.server.scene.add_arrows(
            "/gradient", seg, colors=(255, 0, 180), shaft_radius=width, head_radius=2.5 * width, head_length=6 * width
        )

    # ------------------------------------------------------------------ a plan
    def show_trajectory(self, trajectory: TrajectoryFile) -> None:
        """Play back a plan: its tool path and waypoints, a time scrubber, the clearance along it."""
        if not isinstance(trajectory, TrajectoryFile):
            raise InvalidInputError(
                f"show_trajectory takes a TrajectoryFile (read_trajectory), got {type(trajectory).__name__}"
            )
        if trajectory.robot != self.robot.name or trajectory.waypoints.shape[1] != self.robot.dof:
            raise RobotMismatchError(
                f"the trajectory is for robot '{trajectory.robot}' ({trajectory.waypoints.shape[1]} joints), "
                f"the viewer shows '{self.robot.name}' ({self.robot.dof} joints)"
            )
        self.trajectory = trajectory
        W, t = trajectory.waypoints, trajectory.times
        tool = self.robot.frame_pose(W)[:, :3, 3] if self.robot.workspace_dim == 3 else None
        path = tool if tool is not None else _lift(self.robot.frame_pose(W)[:, :2, 3])
        sc = self.server.scene
        seg = np.stack([path[:-1], path[1:]], 1).astype(np.float32)
        sc.add_line_segments(
            "/trajectory/path", seg, colors=(30, 80, 220), thickness=0.006 if self.robot.workspace_dim == 3 else 0.05
        )
        sc.add_point_cloud(
            "/trajectory/waypoints",
            path.astype(np.float32),
            colors=(30, 80, 220),
            point_size=0.015,
            point_shape="circle",
        )
        if self.robot.dof == 2:
            self._path_q = W
        gui = self.server.gui
        verified = {True: "verified collision-free", False: "NOT verified", None: "no verification record"}
        with gui.add_folder("Trajectory"):
            gui.add_markdown(
                f"**{trajectory.method or 'plan'}**: {len(W)} waypoints, {t[-1]:.2f} s, {verified[trajectory.verified]}"
            )
            self._time = gui.add_slider("time (s)", min=0.0, max=max(float(t[-1]), 1e-3), step=0.01, initial_value=0.0)
            self._time.on_update(lambda _: None if self._syncing else self._locked(self._at_time, self._time.value))
            gui.add_button("play / pause").on_click(lambda _: self._toggle_play())
            if self.field is not None:
                pts = self.cloud if len(self.cloud) else None  # truncated: what a plot shows needs no more
                d = np.asarray(self.field.query(W, pts, grad=False, max_distance=DISTANCE_RANGE).distance)
                uplot = require("viser.uplot")
                gui.add_uplot(
                    (t.astype(np.float64), d.astype(np.float64)),
                    (uplot.Series(label="t (s)"), uplot.Series(label="d (rad, to 0.5)", stroke="#1f4fd6", width=2)),
                    title="field clearance along the plan",
                    aspect=2.0,
                )
        self._at_time(0.0)

    def at_time(self, t: float) -> None:
        """Show the plan at time ``t`` (s; clamped to its span), the scrubber with it."""
        if self.trajectory is None:
            raise InvalidInputError("at_time needs a plan: show_trajectory first")
        if not isinstance(t, (int, float, np.integer, np.floating)) or not np.isfinite(t):
            raise NonFiniteInputError(f"at_time takes a finite time in seconds, got {t!r}")
        t = float(np.clip(t, 0.0, self.trajectory.times[-1]))
        with self._lock:
            self._set_slider(self._time, t)
            self._at_time(t)

    def _set_slider(self, slider, value) -> None:
        self._local.syncing = True
        try:
            slider.value = value
        finally:
            self._local.syncing = False

    def _at_time(self, t: float) -> None:
        tr = self.trajectory
        if tr is None:
            return
        k = int(np.clip(np.searchsorted(tr.times, t, side="right") - 1, 0, len(tr.times) - 2))
        if len(tr.times) == 1:
            self.set_configuration(tr.waypoints[0])
            return
        t0, t1 = tr.times[k], tr.times[k + 1]
        a = 0.0 if t1 <= t0 else float(np.clip((t - t0) / (t1 - t0), 0.0, 1.0))
        self.set_configuration((1 - a) * tr.waypoints[k] + a * tr.waypoints[k + 1])

    # ------------------------------------------------------------------ an MPC episode
    def show_episode(self, episode: MPCEpisode) -> None:
        """Replay an MPC episode: the arm, the camera's points and the true box at each step, a step
        scrubber, the field at the measured state and the active rows over time."""
        if not isinstance(episode, MPCEpisode):
            raise InvalidInputError(f"show_episode takes an MPCEpisode, got {type(episode).__name__}")
        if episode.robot != self.robot.name:
            raise RobotMismatchError(f"the episode is of robot '{episode.robot}', the viewer shows '{self.robot.name}'")
        self.episode = episode
        gui = self.server.gui
        with gui.add_folder("MPC episode"):
            gui.add_markdown(
                f"H = {episode.horizon}, {episode.steps} steps of {1e3 * episode.dt:.0f} ms; "
                f"{int(episode.collided.sum())} steps in collision (exact checker)"
            )
            self._step = gui.add_slider("step", min=0, max=max(episode.steps - 1, 1), step=1, initial_value=0)
            self._step_text = gui.add_markdown("")
            self._step.on_update(
                lambda _: None if self._syncing else self._locked(self._at_step, int(self._step.value))
            )
            gui.add_button("play / pause").on_click(lambda _: self._toggle_play())
            t = episode.dt * np.arange(episode.steps)  # step k: the state measured at k dt
            uplot = require("viser.uplot")
            gui.add_uplot(
                (t, episode.active_rows.astype(np.float64), np.clip(episode.phi, -1.0, 1.0)),
                (
                    uplot.Series(label="t (s)"),
                    uplot.Series(label="active rows", stroke="#d62728", width=2),
                    uplot.Series(label="phi (rad)", stroke="#1f4fd6", width=2),
                ),
                title="the barrier over time",
                aspect=2.0,
            )
        self._at_step(0)

    def at_step(self, k: int) -> None:
        """Show the MPC episode at step ``k`` (clamped), the scrubber with it."""
        if self.episode is None:
            raise InvalidInputError("at_step needs an MPC episode: show_episode first")
        if not isinstance(k, (int, np.integer)):
            raise InvalidInputError(f"at_step takes a step number (int), got {k!r}")
        k = int(np.clip(k, 0, self.episode.steps - 1))
        with self._lock:
            self._set_slider(self._step, k)
            self._at_step(k)

    def _at_step(self, k: int) -> None:
        ep = self.episode
        if ep is None:
            return
        k = int(np.clip(k, 0, ep.steps - 1))
        sc = self.server.scene
        seen = ep.seen[k]
        color = (230, 60, 40) if ep.collided[k] else (240, 150, 30)
        sc.add_point_cloud(
            "/mpc/seen",
            _lift(seen) if len(seen) else np.zeros((1, 3), np.float32),
            colors=color,
            point_size=0.012 if self.robot.workspace_dim == 3 else 0.06,
            visible=len(seen) > 0,
        )
        centre, size = ep.boxes[k]
        if np.all(np.isfinite(centre)):
            dims = tuple(size) if len(size) == 3 else (*size, 0.05)
            pos = centre if len(centre) == 3 else (*centre, 0.0)
            sc.add_box("/mpc/box", dimensions=dims, color=(240, 150, 30), position=pos, opacity=0.25)
        else:
            sc.add_box("/mpc/box", dimensions=(0.01, 0.01, 0.01), color=(240, 150, 30), visible=False)
        verdict = "**in collision** (exact checker)" if ep.collided[k] else "free"
        self._step_text.content = (
            f"t = {k * ep.dt:.2f} s: the field at the measured state {ep.phi[k]:+.3f} rad (all clouds), "
            f"{int(ep.active_rows[k])} safety rows at their bound, {len(seen)} camera points; "
            f"the step's motion {verdict}"
        )
        if self._slice_image is not None and not self._recording:  # the slice of the cloud the step saw
            self._slice = cspace_slice(self.field, np.concatenate([self.cloud, np.asarray(seen, np.float32)]))
        self._extra = np.asarray(seen, np.float32).reshape(-1, self.robot.workspace_dim)
        self.set_configuration(ep.states[k])  # what step k measured: seen[k], boxes[k] and phi[k] are of it

    # ------------------------------------------------------------------ playing in time
    def _locked(self, method, *args) -> None:
        with self._lock:
            method(*args)

    def _toggle_play(self) -> None:
        with self._lock:
            if self._playing.is_set():
                self._playing.clear()
                return
            self._playing.set()
            self._player = threading.Thread(target=self._play, daemon=True, name="cssdf-view-play")
            self._player.start()

    def _stop_playing(self) -> None:
        """Pause, and wait for the playing thread to finish its frame."""
        self._playing.clear()
        player = self._player
        if player is not None and player is not threading.current_thread():
            player.join(timeout=5.0)

    def _play(self) -> None:
        """Advance the plan's time or the episode's step in real time; the last frame is the end's."""
        frame = 1.0 / PLAYBACK_FPS
        try:
            while self._playing.is_set():
                t0 = time.monotonic()
                with self._lock:
                    if self.server is None or not self._playing.is_set():
                        break
                    if self.trajectory is not None:
                        end = float(self.trajectory.times[-1])
                        t = min(float(self._time.value) + frame, end)
                        self.at_time(t)
                        if t >= end:
                            break
                    elif self.episode is not None:
                        last = self.episode.steps - 1
                        k = min(int(self._step.value) + max(1, int(round(frame / self.episode.dt))), last)
                        self.at_step(k)
                        if k >= last:
                            break
                    else:
                        break
                time.sleep(max(0.0, frame - (time.monotonic() - t0)))
        finally:
            self._playing.clear()

    # ------------------------------------------------------------------ offline recording
    def save_html(self, path: str | Path) -> Path:
        """The scene as one self-contained HTML file (opens from disk, no server); with a plan or an
        episode shown, its playback in time."""
        path = Path(path)
        self._stop_playing()  # outside the lock: the playing thread may be waiting for it
        with self._lock:
            serializer = self.server.get_scene_serializer()
            self._recording = True
            try:
                if self.trajectory is not None:
                    end = float(self.trajectory.times[-1])
                    frames = np.append(np.arange(0.0, end, 1.0 / PLAYBACK_FPS), end)  # the goal is the last frame
                    for t in frames:
                        self._at_time(float(t))
                        serializer.insert_sleep(1.0 / PLAYBACK_FPS)
                elif self.episode is not None:
                    steps = list(range(0, self.episode.steps, MPC_EVERY))
                    steps += [self.episode.steps - 1] if steps[-1] != self.episode.steps - 1 else []
                    for k in steps:
                        self._at_step(k)
                        serializer.insert_sleep(MPC_EVERY * self.episode.dt)
                else:
                    serializer.insert_sleep(0.1)
                html = serializer.as_html()  # the recording ends here: what follows is the live view's
            finally:
                self._recording = False
            if self.trajectory is not None:
                self._at_time(float(self._time.value))
            elif self.episode is not None:
                self._at_step(int(self._step.value))
        atomic_write_text(path, html)
        return path

    # ------------------------------------------------------------------ lifetime
    def close(self) -> None:
        """Stop the server (idempotent)."""
        self._stop_playing()
        server, self.server = getattr(self, "server", None), None
        if server is not None:
            with contextlib.redirect_stdout(io.StringIO()):  # "(viser) Server stopped"
                server.stop()

    def __enter__(self) -> "Viewer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
