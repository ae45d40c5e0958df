import json

import numpy as np
import pytest

from cssdf.errors import InvalidInputError
from cssdf.experiments.perturb import perturbed_replays


def test_unmoved_replays_are_the_jobs_run_and_moved_ones_move_by_eps(planar_mpc_job):
    """eps = 0: every replay is the run as the job logged it (same generator state, fresh controller);
    eps > 0: each start is moved by exactly eps."""
    logged = [json.loads(line) for line in (planar_mpc_job / "mpc_planar2.jsonl").read_text().splitlines()][2]
    assert logged["run"] == 1
    same = perturbed_replays("planar2", run=1, horizon=1, count=2, eps=0.0, seed=3)
    for rep in same:
        assert (rep.collided_steps, rep.fallbacks, rep.reached_at) == (
            logged["collided"],
            logged["fallbacks"],
            logged["reached_at"],
        )
    moved = perturbed_replays("planar2", run=0, horizon=1, count=2, eps=1e-3, seed=3)
    assert [np.linalg.norm(r.offset) for r in moved] == pytest.approx([1e-3, 1e-3])
    assert not np.allclose(moved[0].offset, moved[1].offset)


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(run=-1), "run >= 0"),
        (dict(count=0), "count >= 1"),
        (dict(eps=float("nan")), "eps"),
        (dict(eps=-1.0), "eps"),
    ],
)
def test_bad_input(kw, match):
    args = dict(robot="planar2", run=0, horizon=1, count=1, eps=1e-9) | kw
    with pytest.raises(InvalidInputError, match=match):
        perturbed_replays(**args)
