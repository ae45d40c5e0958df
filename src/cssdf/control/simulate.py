"""Closed-loop runs of a controller among a moving obstacle, judged by the exact checker.

A run: the robot starts at ``start`` and is sent to ``goal`` (the MPC's reference); an obstacle moves in
a straight line at constant speed; every ``dt`` the sensor gives the controller a fresh cloud (the static
scene's points plus what it sees of the obstacle), the controller answers a velocity, the robot moves by
``dt * u``. Collisions are judged by the exact checker against the obstacle's true geometry and the
static scene, at every step and between steps (the step's motion at <= 0.01 rad, the obstacle at the
matching time).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from ..robots.motion import densify
from ..scenes.primitives import Box, Pose, Rectangle
from ..scenes.scene import Scene
from ..scenes.shadow import fill_shadow


@dataclass(frozen=True)
class MovingObstacle:
    """A box (3-D, ``size (3,)``) or rectangle (2-D, ``size (2,)``) whose centre is ``start + velocity t``
    while ``since <= t <= until`` (s); before it has not come, after it has left (``at`` gives None)."""

    size: np.ndarray
    start: np.ndarray
    velocity: np.ndarray
    since: float = 0.0
    until: float = np.inf

    def at(self, t: float):
        if not self.since <= t <= self.until:
            return None
        c = np.asarray(self.start) + np.asarray(self.velocity) * t
        if len(c) == 2:
            return Rectangle(c, np.asarray(self.size), 0.0, "moving")
        return Box(np.asarray(self.size), Pose(position=c), "moving")


@dataclass(frozen=True)
class Sensor:
    """What the controller sees of the obstacle: surface points ``spacing`` apart; in 3-D only those facing
    ``camera`` (a depth camera sees the near side), ``noise`` (m, Gaussian) and a random share ``dropout``
    (0 .. 1, drawn per frame) of them missing, so the count changes every frame. ``shadow`` (m, default 0):
    the space the returns hide treated as occupied within that distance of them, filled on a grid of
    ``shadow_step`` (m; twice ``spacing`` when None) (scenes/shadow.py ``fill_shadow``)."""

    spacing: float
    camera: np.ndarray | None = None
    noise: float = 0.0
    dropout: float = 0.0
    shadow: float = 0.0
    shadow_step: float | None = None

    @property
    def fills_shadow(self) -> bool:
        return self.shadow > 0 and self.camera is not None

    @property
    def fill_step(self) -> float:
        return self.shadow_step or 2 * self.spacing

    def points(self, prim, rng: np.random.Generator) -> np.ndarray:
        p = prim.surface_points(self.spacing)
        if self.camera is not None:
            half = np.asarray(prim.size) / 2
            local = prim.pose.to_local(p)
            n = np.where(np.abs(np.abs(local) - half) < 1e-6, np.sign(local), 0.0)  # outward face normals
            n = n @ np.asarray(prim.pose.rotation).T
            p = p[np.einsum("nd,nd->n", n, self.camera - p) > 0]
        if self.dropout > 0:
            p = p[rng.random(len(p)) >= rng.uniform(0, self.dropout)]
        if self.noise > 0:
            p = p + rng.normal(0, self.noise, p.shape)
        if self.fills_shadow:
            p = fill_shadow(p, self.camera, self.shadow, self.fill_step)
        return p.astype(np.float32)


@dataclass
class Episode:
    steps: int = 0
    collided_steps: int = 0
    max_speed: float = 0.0
    loop_s: list = field(default_factory=list)
    reached_at: float | None = None
    fallbacks: int = 0
    interior_point: int = 0  # QPs the controller's stall solver answered (SafeMPC stall_solver)
    deadline_hits: int = 0  # steps whose deadline cut a stage (SafeMPC last_info.deadline_hits)
    p99_s: float | None = None  # the run's 99th-percentile step time where loop_s is not kept (a log's run)

    @property
    def p99(self) -> float:
        """The run's 99th-percentile step time (s)."""
        return float(np.percentile(self.loop_s, 99)) if self.p99_s is None else self.p99_s

    trajectory: list = field(default_factory=list)
    constrained: list = field(default_factory=list)  # per step: a safety row bound with an obstacle point deciding phi
    seen: list = field(default_factory=list)  # per step: the obstacle's points as the sensor saw them (keep_trajectory)
    active_rows: list = field(default_factory=list)  # per step: the safety rows at their bound (MPCInfo.active)
    phi: list = field(default_factory=list)  # per step: the field at the measured state (MPCInfo.phi, rad)
    collided: list = field(default_factory=list)  # per step: the motion of that step collided (the exact checker)

    @property
    def any_collision(self) -> bool:
        return self.collided_steps > 0


def run_episode(
    controller,
    checker,
    start: np.ndarray,
    goal: np.ndarray,
    obstacle: MovingObstacle,
    sensor: Sensor,
    static: Scene,
    static_points: np.ndarray,
    duration: float,
    dt: float,
    rng: np.random.Generator,
    goal_tol: float = 0.02,
    keep_trajectory: bool = False,
    separate: bool = False,
) -> Episode:
    """One run (module doc). ``separate``: the controller gets ``[static_points, seen]``, the cell's
    static map and what the sensor sees of the obstacle as two clouds (SafeMPC keeps a barrier per
    cloud), instead of their union."""
    controller.reset()
    q = np.asarray(start, np.float64).copy()
    ep = Episode()
    dim = len(obstacle.start)
    for k in range(int(round(duration / dt))):
        t = k * dt
        prim = obstacle.at(t)
        seen = sensor.points(prim, rng) if prim is not None else np.zeros((0, dim), np.float32)
        pts = (
            [static_points.reshape(-1, dim), seen]
            if separate
            else np.concatenate([static_points.reshape(-1, dim), seen])
        )
        t0 = time.perf_counter()
        u = controller.step(q, goal, pts)
        ep.loop_s.append(time.perf_counter() - t0)
        q_next = q + dt * u
        ep.max_speed = max(ep.max_speed, float(np.abs(u).max()))
        hit = _collides(checker, q, q_next, obstacle, static, t, dt)
        ep.collided_steps += int(hit)
        ep.steps += 1
        q = q_next
        if keep_trajectory:
            info = controller.last_info
            ep.trajectory.append(q.copy())
            ep.constrained.append(bool(info.active) and info.index >= 0)
            ep.seen.append(np.asarray(seen, np.float32))
            ep.active_rows.append(len(info.active))
            ep.phi.append(float(info.phi))
            ep.collided.append(bool(hit))
        if ep.reached_at is None and np.linalg.norm(q - goal) < goal_tol and t + dt > obstacle.until:
            ep.reached_at = t + dt
    ep.fallbacks = controller.last_info.fallbacks
    ep.interior_point = getattr(controller.last_info, "interior_point", 0)
    ep.deadline_hits = getattr(controller.last_info, "deadline_hits", 0)
    return ep


def skip_episode(
    obstacle: MovingObstacle, sensor: Sensor, duration: float, dt: float, rng: np.random.Generator
) -> None:
    """Draw from ``rng`` what ``run_episode`` draws for this obstacle, and nothing else: the sensor's noise
    and dropout depend on the obstacle's seen surface alone (not on the robot), so a job's later runs get
    the noise they get in the whole job (experiments/mpc.py ``only``). The shadow fill draws nothing."""
    plain = replace(sensor, shadow=0.0)
    for k in range(int(round(duration / dt))):
        prim = obstacle.at(k * dt)
        if prim is not None:
            plain.points(prim, rng)


def _collides(checker, q0, q1, obstacle, static, t, dt) -> bool:
    states, _ = densify(np.stack([q0, q1]), 0.01)
    states = states[1:]
    times = t + dt * np.arange(1, len(states) + 1) / len(states)
    if np.asarray(checker.self_collision(states)).any():
        return True
    for s, tt in zip(states, times):
        prim = obstacle.at(tt)
        scene = replace(static, obstacles=tuple(static.obstacles) + ((prim,) if prim is not None else ()))
        if len(scene) and np.asarray(checker.scene_collision(s[None], scene))[0]:
            return True
    return False
