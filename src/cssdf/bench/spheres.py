"""Shipped Panda spheres beside the cuRobo reference set: count, mesh coverage, protrusion, volume excess."""

from __future__ import annotations

from ..geometry.spherize import evaluate_spheres
from ..robots.registry import load_robot
from ..robots.sphere_file import read_spheres
from ..scenes.benchmarks import FRANKA_SPHERES
from .._tables import markdown_table

REFERENCE = FRANKA_SPHERES  # cuRobo's Panda spheres (robometrics, MIT), shipped in the package


def run(samples: int = 30000) -> str:
    robot = load_robot("panda")
    sets = {"cssdf (shipped)": read_spheres(robot.description.spheres)}
    if REFERENCE.exists():
        sets["cuRobo reference"] = read_spheres(REFERENCE)
    rows = []
    per_link = {}
    for name, spheres in sets.items():
        reps = evaluate_spheres(robot.urdf_model, spheres, n=samples, seed=11)
        per_link[name] = reps
        hull_weighted = sum(r.coverage for r in reps) / len(reps)
        rows.append(
            [
                name,
                sum(r.count for r in reps),
                max(r.max_protrusion_mm for r in reps),
                hull_weighted,
                min(r.coverage for r in reps),
                sum(r.volume_excess for r in reps) / len(reps),
            ]
        )
    table = markdown_table(
        [
            "sphere set",
            "spheres",
            "max protrusion (mm)",
            "mean link coverage",
            "worst link coverage",
            "mean volume excess",
        ],
        rows,
    )
    link_rows = []
    for i, r in enumerate(per_link["cssdf (shipped)"]):
        row = [r.link, r.count, r.max_protrusion_mm, r.volume_excess]
        if "cuRobo reference" in per_link:
            ref = per_link["cuRobo reference"][i]
            row += [ref.count, ref.max_protrusion_mm, ref.coverage, ref.volume_excess]
        link_rows.append(row)
    link_header = ["link", "ours", "ours protrusion (mm)", "ours excess"]
    if "cuRobo reference" in per_link:
        link_header += ["cuRobo", "cuRobo protrusion (mm)", "cuRobo coverage", "cuRobo excess"]
    return (
        "### Panda collision spheres vs the convex hulls of the collision meshes "
        f"({samples} surface samples per link)\n\n"
        f"{table}\n\nCoverage: share of hull-surface samples inside some sphere of the link. Volume excess: "
        "(sphere-union volume - hull volume) / hull volume (negative: the spheres hold less than the hull).\n\n"
        f"{markdown_table(link_header, link_rows)}\n"
    )
