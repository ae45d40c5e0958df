"""An MPC episode as the viewer replays it: the arm's states, what the camera saw at every step, the
obstacle's true box, and the barrier's active rows, saved as one ``.npz`` (``MPCEpisode.save`` / ``load``).

A logged run of ``cssdf experiment mpc`` is simulated again to make one (``from_log``: the same draw,
controller and sensor noise as the job; experiments/mpc.py ``replay_logged_run``).
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._io import atomic_write_bytes
from ..errors import FileFormatError, MissingFileError, RobotMismatchError
from ..experiments.mpc import DT, Replay, replay_logged_run

FORMAT = "cssdf-mpc-episode-1"
FIELDS = (
    "format", "robot", "label", "dt", "horizon", "states", "goal", "seen", "seen_counts", "static_points", "boxes",
    "active_rows", "phi", "collided",
)  # fmt: skip


@dataclass(frozen=True)
class MPCEpisode:
    """``robot`` (name), ``dt`` (s), ``horizon`` (H), ``states (T + 1, dof)`` (the start first),
    ``goal (dof,)``, ``seen`` (T arrays ``(N_k, dim)``: the obstacle's points as the camera gave them at
    step k), ``static_points (M, dim)`` (the cell's map), ``boxes (T, 2, dim)`` (the true obstacle's centre
    and size at step k, NaN while absent), ``active_rows (T,)`` (safety rows at their bound), ``phi (T,)``
    (the field at the measured state, rad), ``collided (T,)`` (the exact checker's verdict on the step's
    motion), ``label`` (where it came from)."""

    robot: str
    dt: float
    horizon: int
    states: np.ndarray
    goal: np.ndarray
    seen: list
    static_points: np.ndarray
    boxes: np.ndarray
    active_rows: np.ndarray
    phi: np.ndarray
    collided: np.ndarray
    label: str = ""

    @property
    def steps(self) -> int:
        return len(self.seen)

    @classmethod
    def from_replay(cls, replay: Replay) -> "MPCEpisode":
        ep, st, run = replay.episode, replay.setting, replay.run
        dim = len(run.obstacle.start)
        boxes = np.full((ep.steps, 2, dim), np.nan)
        for k in range(ep.steps):
            prim = run.obstacle.at(k * DT)
            if prim is not None:
                centre = prim.center if dim == 2 else prim.pose.position
                boxes[k] = (centre, prim.size)
        return cls(
            robot=st.robot,
            dt=DT,
            horizon=replay.horizon,
            states=np.vstack([run.start[None], np.asarray(ep.trajectory)]),
            goal=np.asarray(run.goal, np.float64),
            seen=[np.asarray(s, np.float32).reshape(-1, dim) for s in ep.seen],
            static_points=np.asarray(st.static_points, np.float32).reshape(-1, dim),
            boxes=boxes,
            active_rows=np.asarray(ep.active_rows, np.int64),
            phi=np.asarray(ep.phi, np.float64),
            collided=np.asarray(ep.collided, bool),
            label=f"{replay.command} (run {replay.index}, H = {replay.horizon})",
        )

    @classmethod
    def from_log(cls, log: str | Path, horizon: int | None = None, run: int = 0) -> "MPCEpisode":
        """Run ``run`` of the job logged in ``log`` at ``horizon`` (default: its first), simulated again."""
        return cls.from_replay(replay_logged_run(log, horizon, run))

    def save(self, path: str | Path) -> Path:
        """The episode as one ``.npz`` at ``path``, written atomically."""
        path = Path(path)
        counts = np.array([len(s) for s in self.seen], np.int64)
        dim = self.boxes.shape[-1]
        buf = io.BytesIO()
        np.savez_compressed(
            buf,
            format=np.array(FORMAT),
            robot=np.array(self.robot),
            label=np.array(self.label),
            dt=np.array(self.dt),
            horizon=np.array(self.horizon),
            states=self.states,
            goal=self.goal,
            seen=np.concatenate(self.seen).astype(np.float32) if len(self.seen) else np.zeros((0, dim), np.float32),
            seen_counts=counts,
            static_points=self.static_points,
            boxes=self.boxes,
            active_rows=self.active_rows,
            phi=self.phi,
            collided=self.collided,
        )
        atomic_write_bytes(path, buf.getvalue())
        return path

    @classmethod
    def load(cls, path: str | Path, robot=None) -> "MPCEpisode":
        """An episode ``save`` wrote; with ``robot`` given, one of another robot is a ``RobotMismatchError``."""
        path = Path(path)
        if not path.is_file():
            raise MissingFileError(f"MPC episode file {path} does not exist")
        try:
            z = np.load(path, allow_pickle=False)
        except (ValueError, OSError, EOFError) as exc:
            raise FileFormatError(f"{path}: not an MPC episode file ({exc}); MPCEpisode.save writes one") from exc
        if not isinstance(z, np.lib.npyio.NpzFile):
            raise FileFormatError(f"{path}: an array, not an MPC episode file (MPCEpisode.save writes one)")
        with z:
            missing = [k for k in FIELDS if k not in z.files]
            if missing:
                raise FileFormatError(f"{path}: not an MPC episode file (no {', '.join(missing)})")
            if str(z["format"]) != FORMAT:
                raise FileFormatError(f"{path}: format {str(z['format'])!r}, this cssdf reads {FORMAT!r}")
            d = {k: z[k] for k in FIELDS}
        T, counts = len(d["seen_counts"]), d["seen_counts"]
        lengths = {k: len(d[k]) for k in ("boxes", "active_rows", "phi", "collided")}
        if len(d["states"]) != T + 1 or set(lengths.values()) != {T} or int(counts.sum()) != len(d["seen"]):
            raise FileFormatError(
                f"{path}: inconsistent episode ({T} steps, {len(d['states'])} states, {lengths}, "
                f"{int(counts.sum())} counted points of {len(d['seen'])})"
            )
        name = str(d["robot"])
        if robot is not None and name != robot.name:
            raise RobotMismatchError(f"{path} is an MPC episode of robot '{name}', not of '{robot.name}'")
        seen = np.split(d["seen"], np.cumsum(counts)[:-1]) if len(counts) else []
        return cls(
            robot=name,
            dt=float(d["dt"]),
            horizon=int(d["horizon"]),
            states=d["states"],
            goal=d["goal"],
            seen=list(seen),
            static_points=d["static_points"],
            boxes=d["boxes"],
            active_rows=d["active_rows"],
            phi=d["phi"],
            collided=d["collided"],
            label=str(d["label"]),
        )
