"""The safe MPC's control rate where it is paid: closed-loop runs of the MPC experiment, each step timed
whole (field queries, rows, QP), as ``cssdf experiment mpc`` times its CF.

How the inputs are drawn: the first ``RUNS[robot]`` runs of ``cssdf experiment mpc --robot R --seed 0``
(experiments/mpc.py: an obstacle drawn to cross the nominal motion so that tracking alone collides; the
Panda in the ``table_pick`` scene, its 8 257 static points and the box as a depth camera sees it, about
1e4 points a step), closed loop with the shipped controller (its look-ahead on, 2 s) and, in the same
process right after, the same controller with the look-ahead off (``lookahead=None``): what the choice
between passing and waiting costs. Steps are split by the deciding term's distance at the measured
state: **near** (below the field's truncation, the barrier rows in play: what a controller beside an
obstacle, a table or itself pays) and all steps; the look-ahead's cost is in the tail (a choice every
tenth step), so the p99 over all steps stands beside the means. Beside each: the paper's CF at that
horizon (on a GPU) and the issue's target (1 kHz at H = 1, 500 Hz at H = 10).
"""

from __future__ import annotations

import numpy as np

from .._tables import markdown_table
from ..control.mpc import SafeMPC
from ..experiments.mpc import DT, episode, make_runs, sensor_generator, setting
from ..field.pretrained import load_field
from ..geometry.checker import ExactChecker

RUNS = {"planar2": 5, "panda": 2}
HORIZONS = (1, 10)
PAPER_HZ = {1: 280.275, 10: 204.23, 50: 56.425, 100: 39.098}
TARGET_HZ = {1: 1000, 10: 500}
CONTROLLERS = {"shipped (look-ahead 2 s)": {}, "look-ahead off": {"lookahead": None}}  # name: SafeMPC keywords


class _Timed:
    """The controller as ``run_episode`` sees it, recording per step whether a term was within the
    truncation and how many points it was given."""

    def __init__(self, mpc) -> None:
        self.mpc, self.near, self.points = mpc, [], []

    @property
    def last_info(self):
        return self.mpc.last_info

    def reset(self) -> None:
        self.mpc.reset()

    def step(self, q, goal, points):
        u = self.mpc.step(q, goal, points)
        self.near.append(self.mpc.last_info.phi < self.mpc.max_distance - 1e-6)
        clouds = points if isinstance(points, (list, tuple)) else [points]
        self.points.append(sum(0 if c is None else len(c) for c in clouds))
        return u


def step_stats(step_s: np.ndarray, near: np.ndarray) -> dict:
    """``step_s (K,)`` seconds a step, ``near (K,)`` bool -> mean / p95 ms and Hz over the near steps and
    mean / p99 ms and Hz over all (NaN where there are no near steps)."""
    step_s, near = np.asarray(step_s, np.float64), np.asarray(near, bool)
    ms = 1e3 * step_s
    near_ms = ms[near]
    mean_near = float(near_ms.mean()) if near_ms.size else float("nan")
    return {
        "near_steps": int(near.sum()),
        "steps": len(ms),
        "near_mean_ms": mean_near,
        "near_p95_ms": float(np.percentile(near_ms, 95)) if near_ms.size else float("nan"),
        "near_hz": 1e3 / mean_near if near_ms.size else float("nan"),
        "mean_ms": float(ms.mean()),
        "hz": 1e3 / float(ms.mean()),
        "p99_ms": float(np.percentile(ms, 99)),
    }


def measure(robot: str, horizons: tuple, runs: int, controllers: dict = CONTROLLERS) -> dict:
    """Per (controller name, horizon), ``step_stats`` of the first ``runs`` runs closed loop (the field
    loaded and the runs drawn once for all) and the mean points a step; ``controllers``: name -> SafeMPC
    keywords."""
    field = load_field(robot)
    field.warmup()
    checker = ExactChecker(field.robot)
    st = setting(robot)
    drawn = make_runs(field, checker, st, runs, 0)
    out = {}
    for H in horizons:
        for name, keywords in controllers.items():
            timed = _Timed(SafeMPC(field, horizon=H, dt=DT, voxel=st.voxel, **keywords))
            rng = sensor_generator(st, [], 0, H)  # the experiment's, from its first run
            step_s = []
            for r in drawn:
                ep = episode(timed, checker, st, r, rng)
                step_s += ep.loop_s
            out[name, H] = step_stats(np.array(step_s), np.array(timed.near)) | {"points": float(np.mean(timed.points))}
    return out


def run() -> str:
    rows = []
    for robot, runs in RUNS.items():
        for (name, H), s in measure(robot, HORIZONS, runs).items():
            rows.append(
                [
                    robot,
                    H,
                    name,
                    f"{s['near_steps']} / {s['steps']}",
                    round(s["points"]),
                    s["near_mean_ms"],
                    s["near_p95_ms"],
                    round(s["near_hz"]),
                    s["mean_ms"],
                    s["p99_ms"],
                    round(s["hz"]),
                    PAPER_HZ[H],
                    TARGET_HZ[H],
                ]
            )
    header = [
        "robot",
        "H",
        "controller",
        "steps near / all",
        "points a step",
        "near: mean ms",
        "near: p95 ms",
        "near: Hz",
        "all: mean ms",
        "all: p99 ms",
        "all: Hz",
        "paper CF Hz (GPU)",
        "target Hz",
    ]
    return (
        "# Safe MPC control rate (closed loop, the experiment's runs)\n\n"
        + __doc__.split("\n\n", 1)[1].strip()
        + "\n\n"
        + markdown_table(header, rows)
        + "\n"
    )
