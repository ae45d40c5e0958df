"""Is a run's outcome robust, or a knife edge? A diagnostic for the MPC experiment's tables
(docs/control.md, "Experiments"): replay one run with its start moved by ``eps`` rad in ``count``
random directions and count the replays that collide.

A run at a bifurcation goes one way or the other on differences of the last bits of the field's
arithmetic: a rebuilt kernel on another CPU, a thread count, any change of the controller. A table's 0 for
such a run is a draw, not a property of the controller; ``eps = 1e-9`` rad is far below anything a
joint encoder resolves, so replays that differ at that size show which side the run's outcome falls
on by chance. Each replay gets the sensor noise the run has in the whole job (``skip_episode``).

``python -m cssdf.experiments.perturb --robot planar2 --run 23 --horizon 10 --count 10`` prints one line
per replay and the count that collided.
"""

from __future__ import annotations

import argparse
import copy
import math
from dataclasses import dataclass

import numpy as np

from ..control.mpc import SafeMPC
from ..errors import InvalidInputError
from ..field.pretrained import load_field
from ..geometry.checker import ExactChecker
from .controller_flags import add_controller_flags, controller_keywords
from .mpc import DT, episode, make_runs, sensor_generator, setting


@dataclass(frozen=True)
class Replay:
    """One perturbed replay: ``offset (n,)`` added to the run's start, and what the run's log records."""

    offset: np.ndarray
    collided_steps: int
    fallbacks: int
    interior_point: int
    reached_at: float | None


def perturbed_replays(
    robot: str,
    run: int,
    horizon: int,
    count: int = 10,
    eps: float = 1e-9,
    seed: int = 0,
    controller: dict | None = None,
    directions: int = 0,
) -> list[Replay]:
    """Run ``run`` of ``cssdf experiment mpc --robot ROBOT --seed SEED`` at ``horizon``, ``count`` times,
    its start moved by ``eps`` rad along directions drawn from the seed ``directions`` (eps = 0: the run
    as the job ran it, ``count`` times); ``controller``: SafeMPC keywords, as ``cssdf experiment mpc`` takes them."""
    if run < 0 or count < 1 or horizon < 1:
        raise InvalidInputError(
            f"perturbed_replays takes run >= 0, horizon >= 1 and count >= 1, got {run}, {horizon}, {count}"
        )
    if not (math.isfinite(eps) and eps >= 0):
        raise InvalidInputError(f"eps must be a finite number >= 0 (rad), got {eps}")
    field = load_field(robot)
    field.warmup()
    checker = ExactChecker(field.robot)
    st = setting(robot)
    runs = make_runs(field, checker, st, run + 1, seed)
    rng = sensor_generator(st, runs[:run], seed, horizon)
    d = np.random.default_rng(directions).normal(size=(count, field.robot.dof))
    offsets = eps * d / np.linalg.norm(d, axis=1, keepdims=True)
    mpc = SafeMPC(field, horizon=horizon, dt=DT, voxel=st.voxel, **(controller or {}))
    r, out = runs[run], []
    for off in offsets:
        ep = episode(mpc, checker, st, r, copy.deepcopy(rng), start=r.start + off)
        out.append(Replay(off, ep.collided_steps, ep.fallbacks, ep.interior_point, ep.reached_at))
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(prog="python -m cssdf.experiments.perturb", description=__doc__.split("\n\n")[0])
    ap.add_argument("--robot", default="planar2", choices=("planar2", "panda"))
    ap.add_argument("--run", type=int, required=True, help="the run's index in the experiment's draw")
    ap.add_argument("--horizon", type=int, default=10)
    ap.add_argument("--count", type=int, default=10)
    ap.add_argument("--eps", type=float, default=1e-9, help="rad: how far each replay's start is moved")
    ap.add_argument("--seed", type=int, default=0, help="the experiment's seed: which draw of runs")
    ap.add_argument("--directions", type=int, default=0, help="the seed of the directions the start is moved along")
    add_controller_flags(ap)
    a = ap.parse_args(argv)
    reps = perturbed_replays(a.robot, a.run, a.horizon, a.count, a.eps, a.seed, controller_keywords(a), a.directions)
    for i, rep in enumerate(reps):
        goal = "missed" if rep.reached_at is None else f"{rep.reached_at:.2f} s"
        ip = f", {rep.interior_point} interior-point solves" if rep.interior_point else ""
        print(f"replay {i}: {rep.collided_steps} colliding steps, {rep.fallbacks} fallbacks{ip}, goal {goal}")
    hit = sum(rep.collided_steps > 0 for rep in reps)
    print(f"{a.robot} run {a.run}, H = {a.horizon}, start moved by {a.eps:g} rad: {hit} of {len(reps)} replays collide")


if __name__ == "__main__":
    main()
