"""The planning experiments' judge: the share of an output's states the exact checker finds in collision."""

from __future__ import annotations

import numpy as np

from ..robots.motion import densify

JUDGE_RESOLUTION = 0.01  # rad between the judged states


def collision_rate(checker, waypoints: np.ndarray, scene) -> float:
    """The polyline ``waypoints (K, dof)`` densified to 0.01 rad: the share of its states in collision with
    ``scene`` or the robot itself by ``checker`` (the exact mesh checker)."""
    states, _ = densify(np.asarray(waypoints, np.float64), JUDGE_RESOLUTION)
    bad = np.asarray(checker.scene_collision(states, scene)) | np.asarray(checker.self_collision(states))
    return float(bad.mean())
