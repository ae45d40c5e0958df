"""The optimisation baselines' rows of ``cssdf experiment planning``: CHOMP, STOMP (``planning/baselines/``)
and Drake's kinematic trajectory optimisation (``drake_peer.py``), on the same problems as ours.

``--compare`` names a family; each gives its rows (``FAMILIES``): ``chomp`` the straight-line start (the
papers') and ``chomp@sampling`` our verified sampling path as the start (its AT includes that plan's);
``stomp`` and ``stomp@sampling`` alike; ``drake-kto`` from the straight line (3-D robots only).

Every baseline gets **the scene's primitives**, where ours gets the scene's surface cloud: CHOMP and STOMP
a signed ``DistanceGrid`` of the scene (``GRID_RESOLUTION``; a cloud's field would be unsigned, and a
trajectory through an object seen only as its surface would look free), Drake the primitives themselves.
The grid and Drake's plant are built once per scene, outside the AT (``build_ms``), as roboplan's scene
is. Each row is judged like ours: the exact checker at 0.01 rad on the output (``cr``), success as the
baseline reports it, the duration of its time-optimal timing under the same limits.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, replace

from ..errors import InvalidInputError, MissingDependencyError
from ..field.distance_field import DistanceField
from ..geometry.checker import ExactChecker
from ..geometry.distance_grid import DistanceGrid, covering_bounds
from ..planning.baselines import CHOMPOptions, STOMPOptions, chomp, stomp
from ..planning.baselines.trajectory import BaselineResult
from ..planning.obstacles import forget_cloud
from ..planning.planner import plan
from ..robots.robot import Robot
from ..scenes.problem import Problem
from .drake_peer import DrakeKTOOptions, DrakeKTOPeer, require_drake
from .judge import collision_rate

FAMILIES = {"chomp": ("chomp", "chomp@sampling"), "stomp": ("stomp", "stomp@sampling"), "drake-kto": ("drake-kto",)}
GRID_RESOLUTION = {2: 0.01, 3: 0.02}  # m, by workspace dimension: interpolation errors well inside the margins


@dataclass(frozen=True)
class BaselineOptions:
    """The options each baseline runs with: the defaults, with the experiment's time limit and seed."""

    chomp: CHOMPOptions
    stomp: STOMPOptions
    drake: DrakeKTOOptions

    @classmethod
    def of(cls, time_limit: float, seed: int) -> "BaselineOptions":
        return cls(
            chomp=CHOMPOptions(time_limit_s=time_limit),
            stomp=STOMPOptions(time_limit_s=time_limit, seed=seed),
            drake=DrakeKTOOptions(time_limit_s=time_limit),
        )


def baseline_rows(families) -> tuple[str, ...]:
    """The rows the named families give, in order (unknown names are the caller's to refuse)."""
    return tuple(row for f in families if f in FAMILIES for row in FAMILIES[f])


BASELINE_ROWS = frozenset(baseline_rows(FAMILIES))  # every row a family gives


def check_available(families, robot: Robot) -> None:
    """Before any problem runs, not at the first: Drake's family needs drake (``MissingDependencyError``) and
    a 3-D robot (``InvalidInputError``)."""
    if "drake-kto" in families:
        if robot.workspace_dim != 3:
            raise InvalidInputError(f"--compare drake-kto: the Drake peer takes a 3-D robot, not '{robot.name}'")
        require_drake()


def drake_installed() -> bool:
    """Whether the Drake peer can run here (the ``peers`` extra)."""
    try:
        require_drake()
    except MissingDependencyError:
        return False
    return True


class BaselineRunner:
    """Runs baseline rows on one problem after another; keeps one scene's grid and Drake plant at a time."""

    def __init__(
        self, field: DistanceField, checker: ExactChecker, time_limit: float, seed: int, margin: float | None = None
    ) -> None:
        """``margin`` (m): the largest obstacle margin any cost here uses (default: the options' own), which
        the grid must cover beyond the obstacles."""
        self.field, self.checker = field, checker
        self.robot = field.robot
        self.time_limit, self.seed = time_limit, seed
        self.options = BaselineOptions.of(time_limit, seed)
        self.chomp, self.stomp, self.drake_options = self.options.chomp, self.options.stomp, self.options.drake
        own = max(self.chomp.costs.epsilon, self.stomp.costs.epsilon)
        self.margin = own if margin is None else max(own, margin)
        self._key: str | None = None
        self._grid: DistanceGrid | None = None
        self._peer: DrakeKTOPeer | None = None
        self._build_ms: dict[str, float] = {}

    def _scene(self, problem: Problem) -> None:
        key = json.dumps(problem.source, sort_keys=True) if problem.source else problem.name
        if key != self._key:
            self._key, self._grid, self._peer, self._build_ms = key, None, None, {}

    def grid(self, problem: Problem) -> DistanceGrid:
        self._scene(problem)
        if self._grid is None:
            t0 = time.perf_counter()
            res = GRID_RESOLUTION[self.robot.workspace_dim]
            pad = self.margin + float(self.robot.sphere_radius.max()) + 2 * res
            ws = self.robot.workspace_bounds.double().numpy()[:, : self.robot.workspace_dim]
            bounds = covering_bounds(problem.scene.point_cloud(res), ws, pad)
            self._grid = DistanceGrid.from_scene(problem.scene, bounds, res)
            self._build_ms["grid"] = 1e3 * (time.perf_counter() - t0)
        return self._grid

    def drake(self, problem: Problem) -> DrakeKTOPeer:
        self._scene(problem)
        if self._peer is None:
            self._peer = DrakeKTOPeer(self.robot, problem.scene, self.drake_options)
            self._build_ms["drake"] = 1e3 * self._peer.build_time_s
        return self._peer

    def warm_up(self, problem: Problem, rows) -> None:
        """One untimed run of each family among ``rows`` on ``problem``: one-off costs (kernels, imports)."""
        families = {row.partition("@")[0] for row in rows}
        if "chomp" in families:
            chomp(self.robot, problem.start, problem.goal, self.grid(problem), replace(self.chomp, iterations=3))
        if "stomp" in families:
            stomp(self.robot, problem.start, problem.goal, self.grid(problem), replace(self.stomp, iterations=3))
        if "drake-kto" in families:
            self.drake(problem).plan(problem.start, problem.goal)

    def run(self, method: str, problem: Problem) -> dict:
        """One row's record: ``success``, ``time_ms`` (AT), ``length``, ``cr`` (successes), ``duration_s``..."""
        family, _, init = method.partition("@")
        path, extra_ms = None, 0.0
        if init == "sampling":
            forget_cloud()
            r = plan(
                self.field,
                problem.start,
                problem.goal,
                problem.points(),
                scene=problem.scene,
                method="sampling",
                time_limit=self.time_limit,
                seed=self.seed,
            )
            extra_ms = 1e3 * r.planning_time_s
            if not r.success:
                return {"success": False, "time_ms": None, "length": None, "cr": None, "cr_raw": None}
            path = r.waypoints
        if family == "drake-kto":
            out = self.drake(problem).plan(problem.start, problem.goal, initial_path=path)
            build = self._build_ms["drake"]
        else:
            grid = self.grid(problem)
            if family == "chomp":
                out = chomp(self.robot, problem.start, problem.goal, grid, self.chomp, initial_path=path)
            else:
                out = stomp(self.robot, problem.start, problem.goal, grid, self.stomp, initial_path=path)
            build = self._build_ms["grid"]
        return self._record(problem, out, extra_ms, build)

    def _record(self, problem: Problem, out: BaselineResult, extra_ms: float, build_ms: float) -> dict:
        cr = collision_rate(self.checker, out.waypoints, problem.scene) if out.success else None
        return {
            "success": bool(out.success),
            "time_ms": 1e3 * out.planning_time_s + extra_ms,
            "length": out.length,
            "duration_s": out.duration_s,
            "cr": cr,
            "cr_raw": cr,
            "iterations": out.iterations,
            "reason": out.reason,
            "build_ms": build_ms,
        }
