"""Could a planar arm still have avoided the moving obstacle? A diagnostic for the MPC experiment's
colliding runs (docs/control.md): backward "escape" sets on a C-space grid.

The grid's spacing is one step at the speed limit (``u_max dt``), so in one step the arm reaches exactly
the 3 x 3 neighbourhood of its cell. A cell is escapable at step ``k`` when the arm is free there at time
``k dt`` and a neighbour is escapable at step ``k + 1``; once the obstacle has left, every free cell is.
Free means the robot's conservative spheres clear of the obstacle and no self-collision. The spheres
contain the robot's geometry, so an escape found here exists for the exact geometry too (the converse
does not hold); the field, built on the same spheres, sees no more free space than this. Motion between
steps is not checked, and the arm's state is rounded to its cell: a diagnostic, not a certificate.

``python -m cssdf.experiments.escape --run 23 --horizon 1`` replays run 23 of ``cssdf experiment mpc
--robot planar2 --seed 0`` with the shipped controller (or the one its SafeMPC flags set: ``--lookahead off``)
and prints the last step from which the arm could
still have escaped.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass

import numpy as np
import torch
from scipy.ndimage import binary_dilation

from ..control.mpc import SafeMPC
from ..errors import InvalidInputError
from ..field.pretrained import load_field
from ..geometry.checker import ExactChecker
from ..robots.motion import motion_limits
from .controller_flags import add_controller_flags, controller_keywords
from .mpc import DT, episode, make_runs, sensor_generator, setting


@dataclass(frozen=True)
class EscapeSets:
    """``axis (G,)`` the grid's joint values (both joints), ``escapable (K + 1, G, G)`` per step 0..K
    (K: the first step at which the obstacle has left), ``free (K + 1, G, G)``."""

    axis: np.ndarray
    escapable: np.ndarray
    free: np.ndarray

    def cell(self, q: np.ndarray) -> tuple[int, int]:
        h = self.axis[1] - self.axis[0]
        i = np.clip(np.round((np.asarray(q, np.float64) - self.axis[0]) / h).astype(int), 0, len(self.axis) - 1)
        return int(i[0]), int(i[1])

    def escapable_until(self, trajectory: np.ndarray) -> int:
        """``trajectory (>= K + 1, 2)``, the arm's state at steps 0, 1, .. -> the last step ``k <= K`` up
        to which it stood in an escapable cell at every step (-1: not at step 0; ``K``: it escaped): from
        step ``k + 1`` on, no motion within the speed limit avoids the obstacle."""
        K = len(self.escapable) - 1
        for k in range(min(K + 1, len(trajectory))):
            if not self.escapable[k][self.cell(trajectory[k])]:
                return k - 1
        return K


def escape_sets(robot, obstacle, dt: float) -> EscapeSets:
    """For a 2-joint ``robot`` with equal velocity limits and a ``MovingObstacle`` (control/simulate.py)
    with a finite ``until``."""
    if robot.dof != 2:
        raise InvalidInputError(f"escape_sets grids a 2-joint arm's C-space, got dof {robot.dof}")
    lim = motion_limits(robot)
    if not np.isfinite(obstacle.until):
        raise InvalidInputError("escape_sets needs an obstacle that leaves (finite until)")
    h = float(np.min(lim.velocity)) * dt  # one cell per step on each joint is within both limits
    axis = np.arange(max(lim.lower.max(), -np.pi), min(lim.upper.min(), np.pi) + 1e-9, h)
    G = len(axis)
    Q = np.stack(np.meshgrid(axis, axis, indexing="ij"), -1).reshape(-1, 2)
    body = robot.sphere_body.numpy()
    sph = robot.spheres(torch.as_tensor(Q, dtype=torch.float32)).numpy()[:, body >= 0]  # (G^2, S, 3): the moving links
    self_free = ~np.asarray(robot.self_collision(Q), bool)
    K = int(np.ceil(obstacle.until / dt)) + 1
    free = np.empty((K + 1, G, G), bool)
    for k in range(K + 1):
        prim = obstacle.at(k * dt)
        clear = (
            np.ones(len(Q), bool)
            if prim is None
            else (prim.sdf(sph[..., :2].reshape(-1, 2)).reshape(sph.shape[:2]) > sph[..., 2]).all(1)
        )
        free[k] = (self_free & clear).reshape(G, G)
    escapable = np.empty_like(free)
    escapable[K] = free[K]
    for k in range(K - 1, -1, -1):
        escapable[k] = free[k] & binary_dilation(escapable[k + 1], np.ones((3, 3), bool))
    return EscapeSets(axis, escapable, free)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(prog="python -m cssdf.experiments.escape", description=__doc__.split("\n\n")[0])
    add_controller_flags(ap)
    ap.add_argument("--run", type=int, required=True, help="the run's index in the experiment's draw")
    ap.add_argument("--horizon", type=int, default=1)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    field = load_field("planar2")
    checker = ExactChecker(field.robot)
    st = setting("planar2")
    run = make_runs(field, checker, st, a.run + 1, a.seed)[a.run]
    sets = escape_sets(field.robot, run.obstacle, DT)
    mpc = SafeMPC(field, horizon=a.horizon, dt=DT, voxel=st.voxel, **controller_keywords(a))
    # planar2's sensor draws nothing from the generator, and SafeMPC.reset makes a run independent of the
    # runs before it: this is the experiment's run as its table counted it
    ep = episode(mpc, checker, st, run, sensor_generator(st, [], a.seed, a.horizon), keep_trajectory=True)
    traj = np.concatenate([run.start[None], np.array(ep.trajectory)])
    last = sets.escapable_until(traj)
    print(
        f"run {a.run}, H = {a.horizon}: {ep.collided_steps} colliding steps; escapable at step 0: {last >= 0}; "
        f"escapable up to step {last} (q {np.round(traj[max(last, 0)], 3)}); "
        f"the obstacle leaves at step {len(sets.escapable) - 1}"
    )


if __name__ == "__main__":
    main()
