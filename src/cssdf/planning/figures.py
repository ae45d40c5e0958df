"""Figures of planned trajectories: planar2 in C-space (the field) and in the workspace; the Panda's
swept spheres over the scene."""

from __future__ import annotations

import os

import numpy as np


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def planar_figure(
    field, points: np.ndarray, results: dict, path: str | os.PathLike, scene=None, cells: int = 120
) -> None:
    """One column per result (``{label: PlanResult}``): the C-space field with the path (top) and the
    arm along it among the obstacles (bottom)."""
    plt = _plt()
    robot = field.robot
    lo, hi = robot.lower.numpy(), robot.upper.numpy()
    a0, a1 = np.linspace(lo[0], hi[0], cells), np.linspace(lo[1], hi[1], cells)
    grid = np.stack(np.meshgrid(a0, a1, indexing="ij"), -1).reshape(-1, 2).astype(np.float32)
    phi = np.asarray(field.query(grid, points if len(points) else None, grad=False).distance).reshape(cells, cells)
    n = max(1, len(results))
    fig, ax = plt.subplots(2, n, figsize=(4.2 * n, 8.4), squeeze=False)
    for k, (label, r) in enumerate(results.items()):
        top, bottom = ax[0, k], ax[1, k]
        im = top.imshow(phi.T, origin="lower", extent=(lo[0], hi[0], lo[1], hi[1]), cmap="RdBu", vmin=-1, vmax=1)
        top.contour(a0, a1, phi.T, levels=[0.0], colors="k", linewidths=1)
        w = r.waypoints
        top.plot(w[:, 0], w[:, 1], "-", color="gold" if r.success else "gray", lw=2)
        top.plot(*w[0], "go")
        top.plot(*w[-1], "m*", ms=10)
        top.set_title(
            f"{label}: {'ok' if r.success else 'failed'}, {r.length:.2f} rad, {1e3 * r.planning_time_s:.0f} ms",
            fontsize=9,
        )
        top.set_xlabel("q1 (rad)")
        top.set_ylabel("q2 (rad)")
        bottom.scatter(points[:, 0], points[:, 1], s=2, c="k") if len(points) else None
        for q in w[:: max(1, len(w) // 12)]:
            s = np.asarray(robot.spheres(q.astype(np.float32)))
            bottom.plot(s[:, 0], s[:, 1], "-", color="tab:blue", alpha=0.35)
        s = np.asarray(robot.spheres(w[-1].astype(np.float32)))
        bottom.plot(s[:, 0], s[:, 1], "-", color="m", lw=2)
        bottom.set_aspect("equal")
        bottom.set_xlim(-6.5, 6.5)
        bottom.set_ylim(-6.5, 6.5)
        bottom.set_title("workspace (m)", fontsize=9)
    fig.colorbar(im, ax=ax[0].tolist(), shrink=0.8, label="field (rad)")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def swept_spheres_figure(robot, points: np.ndarray, result, path: str | os.PathLike) -> None:
    """The robot's sphere centres along the trajectory (coloured by time) over the obstacle cloud."""
    plt = _plt()
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    if len(points):
        sub = points[:: max(1, len(points) // 4000)]
        ax.scatter(sub[:, 0], sub[:, 1], sub[:, 2], s=1, c="0.6")
    w = result.waypoints
    pick = w[:: max(1, len(w) // 25)]
    s = np.asarray(robot.spheres(pick.astype(np.float32)))  # (K, S, 4)
    t = np.repeat(np.linspace(0, 1, len(pick)), s.shape[1])
    ax.scatter(s[..., 0].ravel(), s[..., 1].ravel(), s[..., 2].ravel(), c=t, cmap="viridis", s=8)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title(
        f"{result.method}: {'verified' if result.success else 'failed'}, {result.length:.2f} rad, "
        f"{1e3 * result.planning_time_s:.0f} ms"
    )
    fig.savefig(path, dpi=110)
    plt.close(fig)
