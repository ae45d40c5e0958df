"""The browser viewer (``cssdf view``, ``cssdf.view``): viser scenes of robots, fields, plans and MPC
episodes (viewer.py), their offline HTML recordings, and headless-Chromium screenshots (browser.py).
Needs the ``view`` extra (viser)."""

from __future__ import annotations

from ..errors import UnknownRobotError
from ..field.pretrained import load_field
from ..planning.trajectory_file import TrajectoryFile, read_trajectory
from ..robots.registry import load_robot
from .episode import MPCEpisode
from .viewer import Viewer

__all__ = ["MPCEpisode", "Viewer", "view", "view_target"]


def view_target(name: str):
    """A shipped field or checkpoint (by name or path) to view; else a robot (no field readout). An
    unknown name is the robot registry's error, which lists the names."""
    try:
        return load_field(name)
    except UnknownRobotError:
        return load_robot(name)


def view(target="panda", *, scene=None, cloud=None, q=None, trajectory=None, episode=None, port=8080, **kwargs):
    """A running ``Viewer`` of ``target`` (a ``DistanceField``, a ``Robot``, or a shipped field's / robot's
    name), with ``scene``, ``cloud (N, dim)``, ``q (dof,)``, and a ``trajectory`` (a ``TrajectoryFile``, or a
    path to what ``cssdf plan`` wrote) or an MPC ``episode`` (an ``MPCEpisode``, or a path to its .npz; its
    static map is the cloud unless one is given); ``port``: the first port tried. Add to ``viewer.server``
    (viser) as you like; ``viewer.close()`` stops it."""
    if isinstance(target, str):
        target = view_target(target)
    robot = getattr(target, "robot", target)
    if trajectory is not None and not isinstance(trajectory, TrajectoryFile):  # read before a server starts
        trajectory = read_trajectory(trajectory, robot)
    if episode is not None and not isinstance(episode, MPCEpisode):
        episode = MPCEpisode.load(episode, robot)
    if episode is not None and cloud is None:
        cloud = episode.static_points  # the cell's map, coloured by the field
    v = Viewer(target, scene=scene, cloud=cloud, q=q, port=port, **kwargs)
    try:
        if trajectory is not None:
            v.show_trajectory(trajectory)
        if episode is not None:
            v.show_episode(episode)
    except BaseException:
        v.close()
        raise
    return v
