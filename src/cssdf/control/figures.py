"""Figures of a controlled run: three panels (the obstacle enters the affected region, leaves it, the
goal is reached) and an animated GIF."""

from __future__ import annotations

import os

import numpy as np


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def key_steps(ep, dt: float) -> list[tuple[int, str]]:
    """(step, caption) for: the first step a safety row binds, the last one, and the goal."""
    c = np.asarray(ep.constrained, bool)
    on = np.flatnonzero(c)
    first = int(on[0]) if on.size else 0
    last = int(on[-1]) if on.size else len(c) // 2
    goal = int(round(ep.reached_at / dt)) - 1 if ep.reached_at is not None else len(c) - 1
    return [
        (first, "obstacle enters the affected region"),
        (last, "obstacle leaves it"),
        (goal, "goal reached" if ep.reached_at else "end of run"),
    ]


def _draw(ax, robot, q, obstacle, t, trail, dim, static_points=None):
    s = np.asarray(robot.spheres(q.astype(np.float32)))
    prim = obstacle.at(t)
    if dim == 2:
        plt = _plt()
        for x, y, r in s:
            ax.add_patch(plt.Circle((x, y), r, color="tab:blue", alpha=0.35, lw=0))
        if prim is not None:
            p = prim.surface_points(0.02)
            ax.plot(p[:, 0], p[:, 1], ".", ms=1.5, color="tab:red")
        tips = np.asarray(robot.spheres(np.asarray(trail, np.float32)))[:, -1, :2] if len(trail) else np.zeros((0, 2))
        ax.plot(tips[:, 0], tips[:, 1], "-", color="0.5", lw=0.8)
        ax.set_xlim(-6.5, 6.5)
        ax.set_ylim(-6.5, 6.5)
        ax.set_aspect("equal")
    else:
        if static_points is not None and len(static_points):
            sp = static_points[:: max(1, len(static_points) // 1500)]
            ax.scatter(sp[:, 0], sp[:, 1], sp[:, 2], s=1, c="0.75")
        ax.scatter(s[:, 0], s[:, 1], s[:, 2], s=12, c="tab:blue")
        if prim is not None:
            p = prim.surface_points(0.03)
            ax.scatter(p[:, 0], p[:, 1], p[:, 2], s=3, c="tab:red")
        ax.set_xlim(-0.6, 1.0)
        ax.set_ylim(-0.8, 0.8)
        ax.set_zlim(-0.2, 1.2)


def run_figure(robot, ep, obstacle, dt: float, path: str | os.PathLike, static_points=None) -> None:
    plt = _plt()
    dim = robot.workspace_dim
    traj = np.asarray(ep.trajectory)
    fig = plt.figure(figsize=(15, 5))
    for i, (k, caption) in enumerate(key_steps(ep, dt)):
        ax = fig.add_subplot(1, 3, i + 1, **({"projection": "3d"} if dim == 3 else {}))
        _draw(ax, robot, traj[k], obstacle, (k + 1) * dt, traj[: k + 1], dim, static_points)
        ax.set_title(f"t = {(k + 1) * dt:.2f} s: {caption}", fontsize=10)
    fig.savefig(path, dpi=100, bbox_inches="tight")
    plt.close(fig)


def run_gif(robot, ep, obstacle, dt: float, path: str | os.PathLike, static_points=None, frames: int = 60) -> None:
    plt = _plt()
    from matplotlib.animation import FuncAnimation, PillowWriter

    dim = robot.workspace_dim
    traj = np.asarray(ep.trajectory)
    picks = np.linspace(0, len(traj) - 1, min(frames, len(traj))).astype(int)
    fig = plt.figure(figsize=(5, 5))
    ax = fig.add_subplot(1, 1, 1, **({"projection": "3d"} if dim == 3 else {}))

    def frame(i):
        ax.clear()
        k = picks[i]
        _draw(ax, robot, traj[k], obstacle, (k + 1) * dt, traj[: k + 1], dim, static_points)
        ax.set_title(f"t = {(k + 1) * dt:.2f} s", fontsize=10)

    FuncAnimation(fig, frame, frames=len(picks)).save(path, writer=PillowWriter(fps=12))
    plt.close(fig)
