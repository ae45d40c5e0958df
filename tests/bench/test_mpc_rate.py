import math

import numpy as np

from cssdf.bench.mpc_rate import step_stats


def test_step_stats_split_near_steps_from_all():
    s = step_stats(np.array([0.001, 0.003, 0.002, 0.004]), np.array([False, True, False, True]))
    assert (s["near_steps"], s["steps"]) == (2, 4)
    assert math.isclose(s["near_mean_ms"], 3.5) and math.isclose(s["near_hz"], 1e3 / 3.5)
    assert math.isclose(s["mean_ms"], 2.5) and math.isclose(s["hz"], 400.0)
    assert 3.5 < s["near_p95_ms"] <= 4.0 and 3.9 < s["p99_ms"] <= 4.0
    none = step_stats(np.array([0.001]), np.array([False]))
    assert none["near_steps"] == 0 and math.isnan(none["near_mean_ms"]) and math.isnan(none["near_hz"])
