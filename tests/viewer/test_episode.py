"""An MPC episode for the viewer: a logged run simulated again, saved and read back; typed errors for a
file of another robot, a corrupt file, and a run or horizon the log never ran."""

import json
from pathlib import Path

import numpy as np
import pytest

from cssdf.errors import FileFormatError, InvalidInputError, MissingFileError, RobotMismatchError
from cssdf.experiments.mpc import logged_command
from cssdf.viewer.episode import MPCEpisode

LOG = Path(__file__).resolve().parents[2] / "results" / "mpc_planar2_c" / "mpc_planar2.jsonl"


@pytest.fixture(scope="module")
def replayed():
    return MPCEpisode.from_log(LOG, horizon=1, run=0)


def test_a_logged_run_replays_with_its_states_clouds_and_rows(replayed):
    ep = replayed
    row = next(json.loads(x) for x in LOG.read_text().splitlines()[1:] if '"H": 1, "run": 0,' in x)
    assert ep.robot == "planar2" and ep.horizon == 1 and ep.steps == row["steps"] == 500
    assert ep.states.shape == (501, 2) and len(ep.seen) == 500 and ep.boxes.shape == (500, 2, 2)
    assert row["reached_at"] is not None and np.linalg.norm(ep.states[-1] - ep.goal) < 0.02  # reached, as logged
    assert ep.collided.dtype == bool and len(ep.collided) == 500
    present = np.isfinite(ep.boxes[:, 0, 0])
    assert present.any() and all(len(s) > 0 for s, p in zip(ep.seen, present) if p)
    assert ep.active_rows.shape == ep.phi.shape == (500,) and (ep.active_rows > 0).any()
    assert "run 0, H = 1" in ep.label


def test_save_and_load_round_trip(tmp_path, replayed, planar, panda):
    path = replayed.save(tmp_path / "ep.npz")
    back = MPCEpisode.load(path, planar)
    for name in ("states", "goal", "static_points", "boxes", "active_rows", "phi", "collided"):
        np.testing.assert_array_equal(getattr(back, name), getattr(replayed, name))
    assert all(np.array_equal(a, b) for a, b in zip(back.seen, replayed.seen)) and back.label == replayed.label
    with pytest.raises(RobotMismatchError, match="episode of robot 'planar2', not of 'panda'"):
        MPCEpisode.load(path, panda)


def test_bad_episode_files(tmp_path):
    with pytest.raises(MissingFileError):
        MPCEpisode.load(tmp_path / "none.npz")
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(FileFormatError, match="not an MPC episode file"):
        MPCEpisode.load(bad)
    other = tmp_path / "other.npz"
    np.savez(other, x=np.zeros(3))
    with pytest.raises(FileFormatError, match="not an MPC episode file"):
        MPCEpisode.load(other)


def test_bad_logs_and_runs(tmp_path):
    args = logged_command(LOG)
    assert args.robot == "planar2" and args.horizons == [1, 10] and args.runs == 100
    with pytest.raises(InvalidInputError, match="not H = 50"):
        MPCEpisode.from_log(LOG, horizon=50)
    with pytest.raises(InvalidInputError, match="not run 100"):
        MPCEpisode.from_log(LOG, horizon=1, run=100)
    with pytest.raises(MissingFileError):
        MPCEpisode.from_log(tmp_path / "none.jsonl")
    other = tmp_path / "other.jsonl"
    other.write_text(json.dumps({"command": "cssdf experiment planning --robot panda"}) + "\n")
    with pytest.raises(FileFormatError, match="not a cssdf experiment mpc command"):
        MPCEpisode.from_log(other)
    other.write_text("")
    with pytest.raises(FileFormatError, match="not an MPC run log"):
        MPCEpisode.from_log(other)
