"""``DistanceField.pointwise`` (eq. 3 per pair): time and peak memory, and the compiled alternative.

Inputs: Panda configurations uniform in the joint limits, points uniform in the robot's workspace
bounds (a dense grid of obstacle points around the arm, as a C-space map would sample them). Each case
runs in a fresh process, so its peak resident memory is its own.
"""

from __future__ import annotations

import subprocess
import sys

from .._tables import markdown_table

CASE = r"""
import resource, sys, time, torch, cssdf
torch.set_num_threads(2)
B, N, how = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
f = cssdf.load_field("panda")
gen = torch.Generator().manual_seed(0)
q = f.robot.sample_configurations(B, gen)
lo, hi = f.robot.workspace_bounds
pts = lo + (hi - lo) * torch.rand(N, 3, generator=gen)
f.warmup(quiet=True)
f.pointwise(q[:4], pts[:50])
rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
t = time.perf_counter()
if how == "pointwise":
    f.pointwise(q, pts)
else:  # one point per configuration through query on the compiled engine: eq. 4 of one point is eq. 3
    f.engine = "compiled"
    f.query(q.repeat_interleave(N, 0), pts[None].expand(B, -1, -1).reshape(-1, 1, 3), grad=False)
dt = time.perf_counter() - t
print(dt, (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - rss0) / 1024)
"""


def _case(B: int, N: int, how: str) -> tuple[float, float]:
    out = subprocess.run([sys.executable, "-c", CASE, str(B), str(N), how], capture_output=True, text=True, check=True)
    t, mib = map(float, out.stdout.split()[-2:])
    return t, mib


def run() -> str:
    rows = []
    for B, N, how in (
        (1000, 2000, "pointwise"),
        (200, 1000, "pointwise"),
        (200, 1000, "compiled query, one point per configuration"),
    ):
        t, mib = _case(B, N, "pointwise" if how == "pointwise" else "compiled")
        rows.append([how, B, N, t, 1e6 * t / (B * N), mib])
    table = markdown_table(["method", "B", "N", "time (s)", "us per pair", "peak memory growth (MiB)"], rows)
    return (
        "### pointwise (eq. 3 per pair), Panda\n\n"
        + __doc__.split("\n\n")[1].replace("\n", " ")
        + "\n\n"
        + table
        + "\n\n"
        "pointwise works in blocks of 32 768 pairs (field/distance_field.py: POINTWISE_PAIRS); "
        "the target is a memory bound "
        "of 1 GB whatever the input, and time linear in B * N.\n"
    )
