"""What a planner returns."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class PlanResult:
    """``success``: a trajectory was found *and* verified collision-free (planning/verify.py);
    ``waypoints (K, dof)``: the trajectory sampled so that straight lines between consecutive rows
    (<= ``MAX_STEP`` rad apart) are the verified motion; ``times (K,)`` their time stamps (s, from 0);
    ``planning_time_s``: wall time of the whole call, verification included; ``method``; ``info``:
    ``reason`` on failure, and per stage what it cost (``iterations``, ``repairs``, ``costs``,
    ``sampling``, ``optimisation``, ``field_rows_states``, ``verification``, ``approach``)."""

    success: bool
    waypoints: np.ndarray
    times: np.ndarray
    planning_time_s: float
    method: str
    info: dict = field(default_factory=dict)

    @property
    def length(self) -> float:
        """Joint-space length (rad) of the waypoint polyline."""
        if len(self.waypoints) < 2:
            return 0.0
        return float(np.linalg.norm(np.diff(self.waypoints, axis=0), axis=1).sum())
