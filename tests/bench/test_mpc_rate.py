import numpy as np
import pytest

from cssdf.bench.mpc_rate import step_stats


def test_step_stats_split_near_steps_and_stages():
    # (whole, query, solve, look, near, queries, points, cut) per step, seconds
    rows = [
        (0.004, 0.002, 0.001, 0.0005, True, 2, 100, True),
        (0.002, 0.0005, 0.001, 0.0, False, 0, 100, False),
        (0.006, 0.003, 0.001, 0.001, True, 3, 120, False),
        (0.001, 0.0002, 0.0005, 0.0, False, 0, 80, False),
    ]
    s = step_stats(rows)
    assert s["steps"] == 4 and s["near_steps"] == 2 and s["points"] == 100
    assert s["mean_ms"] == pytest.approx(3.25) and s["near_mean_ms"] == pytest.approx(5.0)
    assert s["query_ms"] == pytest.approx(1.425) and s["solve_ms"] == pytest.approx(0.875)
    assert s["look_ms"] == pytest.approx(0.375) and s["queries"] == pytest.approx(1.25) and s["cut"] == 0.25
    assert s["rest_ms"] == pytest.approx(3.25 - 1.425 - 0.875 - 0.375)
    assert s["p99_ms"] == pytest.approx(np.percentile([4, 2, 6, 1], 99))
    far = step_stats([(0.001, 0.0, 0.0005, 0.0, False, 0, 10, False)])
    assert np.isnan(far["near_mean_ms"])
