"""The safe MPC's control rate where it is paid, and where a step's time goes: closed-loop runs of the MPC
experiment, each step timed whole and by stage (``SafeMPC.last_info``).

How the inputs are drawn: the first ``RUNS[robot]`` runs of ``cssdf experiment mpc --robot R --seed 0``
(experiments/mpc.py: an obstacle drawn to cross the nominal motion so that tracking alone collides; the
Panda in the ``table_pick`` scene, its 8 257 static points and the box as a depth camera sees it, about
1e4 points a step), closed loop with the default ``MPCConfig`` at each H. Steps are split by the deciding
term's distance at the measured state: **near** (a term within its truncation: rows in play) and all
steps. The stages: the field at the measured state (the geometric screen, then the queries it leaves:
``query``), the QPs (``solve``), the look-ahead's choice (``look``, after the answer, within the
deadline), and the rest (inputs, the rows over the horizon, bookkeeping). Beside each: the paper's CF at
that H (on a GPU) and the issue's target. The ``moving_truncation cap`` rows: the same runs with a moving
cloud asked out to ``max_distance`` at every step (``MPCConfig(moving_truncation="cap")``) instead of from
need with a coarse copy's closing speed (the default), in the same run.
"""

from __future__ import annotations

import time

import numpy as np

from .._tables import markdown_table
from ..control.mpc import SafeMPC
from ..experiments.mpc import DT, episode, make_runs, sensor_generator, setting
from ..field.pretrained import load_field
from ..geometry.checker import ExactChecker

RUNS = {"planar2": 5, "panda": 2}
HORIZONS = (1, 10, 50, 100)
# the other moving-cloud rule beside the default, in the same run: (horizons, MPCConfig keys)
VARIANTS = {"panda": ((1, 10), {"moving_truncation": "cap"})}
PAPER_HZ = {1: 280.275, 10: 204.23, 50: 56.425, 100: 39.098}
TARGET_HZ = {1: 1000, 10: 500, 50: 200, 100: 200}


class _Timed:
    """The controller as ``run_episode`` sees it, recording each step's stage times, whether a term was
    within its truncation, the field queries it asked and the points it was given."""

    def __init__(self, mpc) -> None:
        self.mpc, self.rows = mpc, []

    @property
    def last_info(self):
        return self.mpc.last_info

    def reset(self) -> None:
        self.mpc.reset()

    def step(self, q, goal, points):
        t = time.perf_counter()
        u = self.mpc.step(q, goal, points)
        whole = time.perf_counter() - t
        i = self.mpc.last_info
        clouds = points if isinstance(points, (list, tuple)) else [points]
        n = sum(0 if c is None else len(c) for c in clouds)
        self.rows.append((whole, i.query_s, i.solve_s, i.look_s, i.index != -2, i.asked, n, bool(i.cut)))
        return u


def step_stats(rows: list) -> dict:
    """``_Timed.rows`` -> mean / p99 ms over all steps and the near ones, each stage's mean and p99 ms, the
    queries a step and the share of steps with a cut."""
    a = np.array(rows, dtype=np.float64)
    ms = 1e3 * a[:, :4]
    near = a[:, 4] > 0
    rest = ms[:, 0] - ms[:, 1:4].sum(1)
    out = {
        "steps": len(a),
        "near_steps": int(near.sum()),
        "points": float(a[:, 6].mean()),
        "mean_ms": float(ms[:, 0].mean()),
        "p99_ms": float(np.percentile(ms[:, 0], 99)),
        "near_mean_ms": float(ms[near, 0].mean()) if near.any() else float("nan"),
        "queries": float(a[:, 5].mean()),
        "cut": float(a[:, 7].mean()),
    }
    for k, name in enumerate(("query", "solve", "look")):
        out[f"{name}_ms"] = float(ms[:, 1 + k].mean())
        out[f"{name}_p99_ms"] = float(np.percentile(ms[:, 1 + k], 99))
    out["rest_ms"] = float(rest.mean())
    return out


def measure(robot: str, horizons: tuple, runs: int, variant: tuple = ((), {})) -> dict:
    """Per horizon, ``step_stats`` of the first ``runs`` runs closed loop (the field loaded and the runs
    drawn once for all); ``variant``: (horizons, MPCConfig keys) of another config, keyed ``(H, "variant")``."""
    field = load_field(robot)
    field.warmup()
    checker = ExactChecker(field.robot)
    st = setting(robot)
    drawn = make_runs(field, checker, st, runs, 0)
    out = {}
    jobs = [(H, H, {}) for H in horizons] + [((H, "variant"), H, variant[1]) for H in variant[0]]
    for key, H, keys in jobs:
        timed = _Timed(SafeMPC(field, horizon=H, dt=DT, voxel=st.voxel, **keys))
        rng = sensor_generator(st, [], 0, H)  # the experiment's, from its first run
        for r in drawn:
            episode(timed, checker, st, r, rng)
        out[key] = step_stats(timed.rows)
    return out


def run() -> str:
    rate, stages = [], []
    for robot, runs in RUNS.items():
        variant = VARIANTS.get(robot, ((), {}))
        for key, s in measure(robot, HORIZONS, runs, variant).items():
            H = key if isinstance(key, int) else key[0]
            keys = ", ".join(f"{k} {v}" for k, v in variant[1].items())
            name = robot if isinstance(key, int) else f"{robot} ({keys})"
            rate.append(
                [
                    name, H, f"{s['near_steps']} / {s['steps']}", round(s["points"]), s["mean_ms"],
                    round(1e3 / s["mean_ms"]), s["p99_ms"], s["near_mean_ms"], f"{100 * s['cut']:.0f} %",
                    PAPER_HZ[H], TARGET_HZ[H],
                ]
            )  # fmt: skip
            stages.append(
                [
                    name, H, s["query_ms"], s["query_p99_ms"], round(s["queries"], 2), s["solve_ms"],
                    s["solve_p99_ms"], s["look_ms"], s["look_p99_ms"], s["rest_ms"],
                ]
            )  # fmt: skip
    rate_header = [
        "robot", "H", "steps near / all", "points a step", "mean ms", "Hz", "p99 ms", "near: mean ms",
        "steps with a cut", "paper CF Hz (GPU)", "target Hz",
    ]  # fmt: skip
    stage_header = [
        "robot", "H", "field: mean ms", "field: p99 ms", "queries a step", "QP: mean ms", "QP: p99 ms",
        "look-ahead: mean ms", "look-ahead: p99 ms", "rest: mean ms",
    ]  # fmt: skip
    return (
        "# Safe MPC control rate (closed loop, the experiment's runs)\n\n"
        + __doc__.split("\n\n", 1)[1].strip()
        + "\n\n"
        + markdown_table(rate_header, rate)
        + "\n\nWhere a step's time goes (the same steps):\n\n"
        + markdown_table(stage_header, stages)
        + "\n"
    )
