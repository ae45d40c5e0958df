"""``make demo``: the main job on shipped defaults (grows with each layer of the pipeline).

Now: both robots' summaries, the exact checker against the sphere model on a real benchmark scene,
pictures of the planar arm and of the Panda's spheres over its collision hulls, and the exact C-space
distance field of the planar arm (the oracle) beside the shipped learned one in ``out/demo/``, and the
shipped Panda field queried on the bookshelf point cloud against the exact mesh checker; then planning
(experiments/demo_planning.py): a planar scene with the three methods, a Panda bookshelf problem.
"""

from __future__ import annotations

from dataclasses import dataclass
from dataclasses import field as dc_field
from pathlib import Path

import numpy as np
import torch

from ..field.pretrained import load_field
from ..geometry.checker import ExactChecker
from ..geometry.hulls import robot_hulls
from ..groundtruth import cspace_distance
from ..robots.registry import load_robot
from ..robots.robot import Robot
from ..scenes import Circle, Rectangle, Scene, scene_2d
from .demo_planning import PlanningDemo, run_planning_demo

SCENE = "bookshelf_small"  # shipped in the package (scenes/benchmarks.py)


@dataclass(frozen=True)
class Check:
    """One printed line of the demo and the numbers it claims (tests/experiments/test_demo.py asserts them)."""

    text: str
    values: dict = dc_field(default_factory=dict)


def _plot_planar(robot: Robot, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scene = scene_2d([Circle(np.array([3.5, 2.5]), 0.6), Rectangle(np.array([-3.0, -3.5]), np.array([1.5, 0.8]), 0.3)])
    checker = ExactChecker(robot)
    qs = np.array([[0.3, 0.5], [1.2, -0.9], [2.4, 2.8], [-1.0, 1.6], [-2.2, -0.6]])
    hit_scene = checker.scene_collision(qs, scene)
    hit_self = robot.self_collision(qs)
    fig, ax = plt.subplots(figsize=(6.5, 6.5))
    lo, hi = robot.workspace_bounds.numpy()
    ax.add_patch(plt.Rectangle(lo, *(hi - lo), fill=False, ls="--", color="0.6", label="workspace bounds"))
    pc = scene.point_cloud(0.1)
    ax.plot(pc[:, 0], pc[:, 1], ".", ms=2, color="k", label="obstacle points")
    for q, hs, hc in zip(qs, hit_scene, hit_self):
        color = "tab:red" if hc else ("tab:orange" if hs else "tab:green")
        for x, y, r in robot.spheres(q):
            ax.add_patch(plt.Circle((x, y), r, color=color, alpha=0.35, lw=0))
        tip = robot.spheres(q)[[0, 15, 31], :2]
        ax.plot(tip[:, 0], tip[:, 1], "-o", color=color, lw=1, ms=3)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_title("planar2: free (green), scene collision (orange), self-collision (red)")
    ax.legend(loc="lower right", fontsize=8)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def _plot_panda(robot: Robot, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pinocchio as pin
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    um = robot.urdf_model
    data = um.model.createData()
    hulls = robot_hulls(um)
    home = robot.home.double().numpy()
    qs = [home, home + [0.8, 0.3, 0, 0.4, 0, -0.3, 0], home + [-1.2, -0.2, 0.5, 0.6, 1.0, 0.6, 0]]
    fig = plt.figure(figsize=(15, 5.5))
    u, v = np.mgrid[0 : 2 * np.pi : 12j, 0 : np.pi : 7j]
    unit = np.stack([np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v)], -1)
    for k, q in enumerate(qs):
        ax = fig.add_subplot(1, len(qs), k + 1, projection="3d")
        pin.forwardKinematics(um.model, data, q)
        tris = []
        for h in hulls:
            M = data.oMi[h.body + 1]
            tris.append(h.vertices[h.triangles] @ M.rotation.T + M.translation)
        ax.add_collection3d(Poly3DCollection(np.concatenate(tris), facecolor="0.5", edgecolor="none", alpha=0.6))
        for x, y, z, r in robot.spheres(q):
            s = unit * r + [x, y, z]
            ax.plot_wireframe(s[..., 0], s[..., 1], s[..., 2], color="tab:blue", lw=0.3, alpha=0.5)
        ax.set_xlim(-0.6, 0.6)
        ax.set_ylim(-0.6, 0.6)
        ax.set_zlim(0.0, 1.2)
        ax.set_box_aspect((1, 1, 1))
        free = "self-collision" if bool(robot.self_collision(q)) else "free"
        ax.set_title(f"panda config {k} ({free})")
    fig.suptitle(f"Panda: {robot.num_spheres} conservative spheres (blue) over the collision hulls (grey)")
    fig.savefig(path, dpi=100, bbox_inches="tight")
    plt.close(fig)


def planar_cspace(robot: Robot, n: int = 72) -> tuple[np.ndarray, np.ndarray, Check]:
    """The exact composite field (eq. 3-4) of planar2 over its joint box for a few obstacle points and
    the shipped learned one, ``(n, n)`` each, with the comparison the demo prints."""
    points = np.array([[3.5, 2.5], [4.1, 2.5], [-3.0, -3.5]])
    axis = np.linspace(-np.pi, np.pi, n)
    q = np.stack(np.meshgrid(axis, axis, indexing="ij"), -1).reshape(-1, 2)
    d, _, _ = cspace_distance(robot, q, points)  # (n*n, 3), composite per point (eq. 3)
    exact = np.where((d < 0).all(1), d.max(1), d.min(1)).reshape(n, n)  # eq. 4 over the set
    learned = load_field("planar2").query(q, points, grad=False).distance.reshape(n, n)
    mae = float(np.abs(learned - exact).mean())
    agree = float(((learned < 0) == (exact < 0)).mean())
    text = (
        f"planar2 field on a {n}x{n} grid: {100 * (exact < 0).mean():.1f} % of the joint box in collision; "
        f"learned vs exact: MAE {mae:.4f} rad, sign agreement {100 * agree:.2f} %"
    )
    return exact, learned, Check(text, {"mae": mae, "sign_agreement": agree, "unknown": int(np.isnan(exact).sum())})


def _plot_planar_cspace(robot: Robot, path: Path, n: int = 72) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import TwoSlopeNorm

    exact, learned, check = planar_cspace(robot, n)
    axis = np.linspace(-np.pi, np.pi, n)
    norm = TwoSlopeNorm(vmin=min(exact.min(), -1e-3), vcenter=0.0, vmax=max(exact.max(), 1e-3))
    fig, axes = plt.subplots(1, 2, figsize=(11, 5))
    for ax, field, title in zip(axes, (exact, learned), ("exact (oracle)", "learned (shipped CSSDF-Net)")):
        im = ax.imshow(field.T, origin="lower", extent=(-np.pi, np.pi, -np.pi, np.pi), cmap="RdBu", norm=norm)
        ax.contour(axis, axis, exact.T, levels=[0.0], colors="k", linewidths=1)
        ax.contour(axis, axis, field.T, levels=[0.0], colors="y", linewidths=1, linestyles="--")
        ax.set_xlabel("q1")
        ax.set_ylabel("q2")
        ax.set_title(f"planar2 {title}")
    fig.colorbar(im, ax=axes, label="d (rad); black: exact boundary, yellow: this panel's")
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return check.text


def scene_check(robot: Robot, configs: int = 500) -> Check:
    """The exact mesh checker against the sphere model on the small bookshelf: the spheres are
    conservative, so no configuration may collide by the meshes alone."""
    scene = Scene.benchmark(SCENE)
    q = robot.sample_configurations(configs, torch.Generator().manual_seed(0))
    mesh = torch.as_tensor(ExactChecker(robot).scene_collision(q, scene))
    s = robot.spheres(q).double()
    sph = (torch.as_tensor(scene.sdf(s[..., :3].reshape(-1, 3))).reshape(configs, -1) < s[..., 3]).any(-1)
    mesh_only = int((mesh & ~sph).sum())
    text = (
        f"{SCENE}: {len(scene)} obstacles; of {configs} random configurations the mesh checker finds "
        f"{int(mesh.sum())} in collision, the spheres {int(sph.sum())}; mesh-only collisions: {mesh_only} (must be 0)"
    )
    return Check(text, {"mesh": int(mesh.sum()), "spheres": int(sph.sum()), "mesh_only": mesh_only})


def field_check(robot: Robot, configs: int = 300) -> Check:
    """The shipped Panda field on the bookshelf point cloud, against the exact mesh checker."""
    import time

    field = load_field("panda")
    field.warmup()  # the timing below is the query's, not the kernels' first compilation
    scene = Scene.benchmark(SCENE)
    cloud = torch.as_tensor(scene.point_cloud(0.01))
    q = robot.sample_configurations(configs, torch.Generator().manual_seed(1))
    t0 = time.perf_counter()
    res, stats = field.query_with_stats(q, cloud)
    dt = time.perf_counter() - t0
    mesh = torch.as_tensor(ExactChecker(robot).scene_collision(q, scene))
    pred = res.distance < 0
    missed, alarms = int((~pred & mesh).sum()), int((pred & ~mesh).sum())
    text = (
        f"panda field, {SCENE} cloud ({len(cloud)} points), {configs} configurations in {1e3 * dt:.0f} ms "
        f"({100 * stats.evaluated / (len(q) * len(cloud)):.2f} % of pairs evaluated after certified culling): "
        f"predicted colliding {int(pred.sum())}, mesh checker colliding {int(mesh.sum())}, "
        f"missed collisions (field safe, mesh colliding) {missed}, false alarms {alarms}"
    )
    return Check(
        text, {"predicted": int(pred.sum()), "mesh": int(mesh.sum()), "missed": missed, "false_alarms": alarms}
    )


def run_demo(out: Path) -> PlanningDemo:
    out.mkdir(parents=True, exist_ok=True)
    planar, panda = load_robot("planar2"), load_robot("panda")
    print(planar.summary())
    print(panda.summary())
    print(scene_check(panda).text)
    print(field_check(panda).text)
    _plot_planar(planar, out / "planar2.png")
    _plot_panda(panda, out / "panda_spheres.png")
    print(_plot_planar_cspace(planar, out / "planar2_cspace.png"))
    print(f"wrote {out / 'planar2.png'}, {out / 'panda_spheres.png'} and {out / 'planar2_cspace.png'}")
    demo = run_planning_demo(out)
    for line in demo.lines:
        print(line)
    return demo
