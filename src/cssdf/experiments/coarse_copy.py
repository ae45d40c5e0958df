"""What a moving cloud's coarse copy costs and how far its answer lies from the cloud's: the measurement
behind ``MPCConfig(moving_truncation="coarse")`` (docs/control.md, "A moving cloud").

``cssdf experiment coarse-copy --runs 2`` drives the first runs of ``cssdf experiment mpc
--robot panda --seed 0`` with the cloud asked out to ``max_distance`` (``moving_truncation="cap"``, so
every step with the box within it is asked exactly), and at each such step also asks, beside the
controller and without changing it: the camera's cloud at the truncation a still term gets (``need``),
and its copies downsampled to each voxel size, out to ``max_distance``. It prints, over those steps, the
network rows of each query and the copies' error (their value less the cloud's where the cloud is within
``max_distance``: never negative, a copy is a subset).
"""

from __future__ import annotations

import argparse

import numpy as np

from ..control.mpc import SafeMPC
from ..field.rules.composite import FAR
from ..field.pretrained import load_field
from ..geometry.checker import ExactChecker
from ..scenes.voxel import voxel_downsample
from .mpc import DT, episode, make_runs, sensor_generator, setting

VOXELS = (0.03, 0.05, 0.08)  # m


class _Measured(SafeMPC):
    """``SafeMPC`` with ``moving_truncation="cap"`` that records, at each step where a moving cloud is
    asked, the rows and values of the cloud at ``max_distance`` and at ``need`` and of its copies."""

    def __init__(self, field, **keys) -> None:
        super().__init__(field, moving_truncation="cap", **keys)
        self.records: list[tuple] = []

    def _measured_rows(self, q, clouds):
        moved = self._screen.changed(clouds)
        need = self.truncations(self._closing.current(1 + len(clouds)))
        out = super()._measured_rows(q, clouds)
        x32 = q[None].astype(np.float32)
        for c, cloud in enumerate(clouds):
            if cloud is None or not moved[1 + c]:
                continue
            row = [*self._ask(x32, cloud, self.max_distance), len(cloud), self._ask(x32, cloud, need[1 + c])[1]]
            for size in VOXELS:
                row += self._ask(x32, voxel_downsample(cloud, size), self.max_distance)
            self.records.append(tuple(row))
        return out

    def _ask(self, x32, points, tau) -> list:
        o, stats = self.field.query_with_stats(x32, points, max_distance=float(tau), self_term=False)
        far = int(np.asarray(o.index)[0]) == FAR
        return [np.inf if far else float(np.asarray(o.distance)[0]), stats.evaluated]


def measure(runs: int = 2, seed: int = 0) -> dict:
    """-> per query kind its median network rows, and per voxel size the copies' error (median, 95th
    percentile, largest) where the cloud is within ``max_distance``; ``steps``: the steps measured."""
    field = load_field("panda")
    field.warmup(quiet=True)
    checker, st = ExactChecker(field.robot), setting("panda")
    mpc = _Measured(field, horizon=1, dt=DT, voxel=st.voxel)
    rng = sensor_generator(st, [], seed, 1)
    for r in make_runs(field, checker, st, runs, seed):
        episode(mpc, checker, st, r, rng)
    a = np.array(mpc.records)
    within = np.isfinite(a[:, 0])
    out = {"steps": len(a), "cloud_rows": float(np.mean(a[:, 1])), "need_rows": float(np.mean(a[:, 3]))}
    for k, size in enumerate(VOXELS):
        value, rows = a[:, 4 + 2 * k], a[:, 5 + 2 * k]
        both = within & np.isfinite(value)
        err = value[both] - a[both, 0]
        out[size] = {
            "rows": float(np.mean(rows)),
            "error": tuple(float(x) for x in (np.median(err), np.percentile(err, 95), err.max()))
            if len(err)
            else (np.nan,) * 3,
        }
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(prog="python -m cssdf.experiments.coarse_copy")
    ap.add_argument("--runs", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    m = measure(args.runs, args.seed)
    print(f"steps with the moving cloud asked: {m['steps']}")
    print(f"network rows a query (mean): the cloud at max_distance {m['cloud_rows']:.0f}, at need {m['need_rows']:.0f}")
    for size in VOXELS:
        med, p95, top = m[size]["error"]
        print(
            f"copy at {100 * size:.0f} cm: {m[size]['rows']:.0f} rows; its value less the cloud's: median {med:.4f}, "
            f"95th percentile {p95:.4f}, largest {top:.4f} rad"
        )


if __name__ == "__main__":
    main()
