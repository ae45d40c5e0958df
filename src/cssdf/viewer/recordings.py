"""The demo's offline viewer recordings: the Panda's bookshelf plan played back, and the planar safe-MPC
run replayed, each one self-contained HTML file beside the demo's PNGs (``cssdf demo``)."""

from __future__ import annotations

from pathlib import Path

from ..experiments.demo_planning import PlanningDemo
from ..field.pretrained import load_field
from ..planning.trajectory_file import trajectory_of
from .episode import MPCEpisode
from .viewer import Viewer

PORT = 8600  # the first port the recording servers try (each a free one from there; they stop at once)


def record_demo(demo: PlanningDemo, out: Path) -> list[Path]:
    """``out/viewer_bookshelf.html`` and ``out/viewer_mpc_planar2.html``."""
    out = Path(out)
    traj = trajectory_of(demo.field.robot, demo.plan, {"problem": "robometrics-demo", "index": demo.problem})
    with Viewer(demo.field, scene=demo.scene, cloud=demo.cloud, q=traj.waypoints[0], port=PORT, verbose=False) as v:
        v.show_trajectory(traj)
        plan = v.save_html(out / "viewer_bookshelf.html")
    episode = MPCEpisode.from_replay(demo.mpc)
    with Viewer(load_field(episode.robot), cloud=episode.static_points, port=PORT, verbose=False) as v:
        v.show_episode(episode)
        mpc = v.save_html(out / "viewer_mpc_planar2.html")
    return [plan, mpc]
