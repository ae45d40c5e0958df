"""Fitting conservative collision spheres to a robot's collision geometry.

Per link, the samples to cover are points on the surface and inside of every collision hull of the link.
For a given count K the fit alternates two steps that each keep every sample covered:

1. each sphere becomes the (approximate, Badoiu-Clarkson) minimum enclosing ball of its samples;
2. each sample moves to the sphere it is deepest inside (``|x - c| - r`` smallest),

which lets spheres whose boundary samples are also inside a neighbour shrink. Counts are allocated
across links greedily by the largest drop in total sphere volume, up to a budget. Finally the spheres
are grown to cover a dense, independent surface sample and padded by ``padding`` so that the gaps
between samples cannot protrude; a third, fresh sample then measures the protrusion that is reported.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, fields

import numpy as np

from .._io import read_yaml_mapping
from ..errors import FileFormatError, RobotModelError, SphereFitError
from .hulls import Hull, robot_hulls


@dataclass(frozen=True)
class SphereFitConfig:
    budget: int = 64  # spheres over the whole robot
    max_per_link: int = 12
    fit_samples: int = 2500  # per link, surface and volume together
    check_samples: int = 60000  # per link, surface only, used to grow spheres
    report_samples: int = 30000  # per link, fresh surface samples for the reported protrusion
    padding: float = 0.0005  # m added to every radius after growing (gaps between check samples)
    iterations: int = 20
    seed: int = 0

    @classmethod
    def from_yaml(cls, path: str | os.PathLike) -> "SphereFitConfig":
        doc = read_yaml_mapping(path, "sphere-fit config")
        known = {f.name for f in fields(cls)}
        unknown = set(doc) - known
        if unknown:
            raise FileFormatError(f"sphere-fit config {path}: unknown keys {sorted(unknown)}")
        return cls(**doc)


@dataclass(frozen=True)
class LinkSphereReport:
    link: str
    count: int
    max_protrusion_mm: float  # > 0: some surface sample lies outside every sphere by this much
    coverage: float  # share of surface samples inside some sphere
    volume_excess: float  # (sphere-union volume - hull volume) / hull volume


@dataclass(frozen=True)
class SphereFitResult:
    spheres: dict[str, np.ndarray]  # link name -> (n, 4) rows of centre (link frame) and radius
    reports: list[LinkSphereReport]

    @property
    def count(self) -> int:
        return sum(len(v) for v in self.spheres.values())

    @property
    def max_protrusion_mm(self) -> float:
        return max(r.max_protrusion_mm for r in self.reports)


def link_hulls(urdf_model) -> dict[str, list[Hull]]:
    """Every link's collision hulls, expressed in the link frame (the frame sphere files use)."""
    out: dict[str, list[Hull]] = {}
    for h in robot_hulls(urdf_model):
        T_link_joint = np.linalg.inv(urdf_model.T_joint_link[h.link])
        out.setdefault(h.link, []).append(h.transformed(T_link_joint))
    return out


def _surface(hulls: list[Hull], n: int, rng: np.random.Generator) -> np.ndarray:
    areas = np.array([_area(h) for h in hulls])
    counts = np.maximum(1, np.round(n * areas / areas.sum()).astype(int))
    return np.concatenate([h.sample_surface(k, rng) for h, k in zip(hulls, counts)] + [h.vertices for h in hulls])


def _area(h: Hull) -> float:
    t = h.vertices[h.triangles]
    return float(0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1).sum())


def _enclosing_balls(
    x: np.ndarray, assign: np.ndarray, centres: np.ndarray, steps: int = 80
) -> tuple[np.ndarray, np.ndarray]:
    """Badoiu-Clarkson for all clusters at once; radii are exact maxima, so coverage is exact. Each step
    measures every point to its own cluster's centre only (rows grouped by cluster, original order kept
    inside a group, so the farthest point is the first of its ties, as an argmax over all rows gives); an
    empty cluster's centre steps towards ``x[0]`` and its radius is 0."""
    K = len(centres)
    order = np.argsort(assign, kind="stable")
    xs, a = x[order], assign[order]
    counts = np.bincount(assign, minlength=K)
    filled = np.flatnonzero(counts)
    starts = (np.cumsum(counts) - counts)[filled]
    c = centres.copy()
    far = np.zeros(K, dtype=np.intp)  # rows of x; an empty cluster's stays 0
    for i in range(1, steps + 1):
        d = np.linalg.norm(xs - c[a], axis=-1)
        top = np.full(K, -1.0)
        top[filled] = np.maximum.reduceat(d, starts)
        ties = np.flatnonzero(d == top[a])
        groups, first = np.unique(a[ties], return_index=True)
        far[groups] = order[ties[first]]
        c += (x[far] - c) / (i + 1)
    d = np.linalg.norm(xs - c[a], axis=-1)
    r = np.zeros(K)
    r[filled] = np.maximum.reduceat(d, starts)
    return c, r


def _kmeans_init(x: np.ndarray, K: int, rng: np.random.Generator) -> np.ndarray:
    c = [x[rng.integers(len(x))]]
    for _ in range(1, K):
        d2 = np.min(((x[:, None] - np.array(c)[None]) ** 2).sum(-1), axis=1)
        c.append(x[rng.choice(len(x), p=d2 / d2.sum())])
    c = np.array(c)
    for _ in range(10):  # a few Lloyd steps give compact clusters to start from
        a = ((x[:, None] - c[None]) ** 2).sum(-1).argmin(1)
        c = np.array([x[a == k].mean(0) if np.any(a == k) else c[k] for k in range(K)])
    return c


class UnionVolume:
    """Monte Carlo volume of a union of spheres on fixed probe points (comparable across fits)."""

    def __init__(self, hulls: list[Hull], rng: np.random.Generator, n: int = 40000) -> None:
        v = np.concatenate([h.vertices for h in hulls])
        lo, hi = v.min(0), v.max(0)
        pad = 0.6 * (hi - lo).max()
        self.lo, self.hi = lo - pad, hi + pad
        probes = self.lo + rng.random((n, 3)) * (self.hi - self.lo)
        self.probes = probes[np.argsort(probes[:, 0], kind="stable")]
        self._x = self.probes[:, 0].copy()
        self.cell = float(np.prod(self.hi - self.lo)) / n

    def __call__(self, spheres: np.ndarray) -> float:
        # probes sorted along x: a sphere measures only those within its x-extent, widened past rounding
        # (the same distances as over all probes, so the same count)
        inside = np.zeros(len(self.probes), dtype=bool)
        for c, r in zip(spheres[:, :3], spheres[:, 3]):
            reach = r * (1 + 1e-9) + 1e-12
            a, b = np.searchsorted(self._x, [c[0] - reach, c[0] + reach])
            d = np.linalg.norm(self.probes[a:b] - c, axis=-1)
            inside[a:b] |= d < r
        return float(inside.sum()) * self.cell


def fit_k(x: np.ndarray, K: int, iterations: int, rng: np.random.Generator, cost, restarts: int = 3) -> np.ndarray:
    """``(K, 4)`` spheres covering every row of ``x: (N, 3)`` with the smallest ``cost`` (over restarts)."""
    fits = [_fit_once(x, K, iterations, rng, cost) for _ in range(restarts)]
    return min(fits, key=cost)


def _fit_once(x: np.ndarray, K: int, iterations: int, rng: np.random.Generator, cost_fn) -> np.ndarray:
    c = _kmeans_init(x, K, rng)
    assign = ((x[:, None] - c[None]) ** 2).sum(-1).argmin(1)
    best, best_cost = None, np.inf
    for _ in range(iterations):
        c, r = _enclosing_balls(x, assign, c)
        cost = cost_fn(np.c_[c, r])
        if cost < best_cost - 1e-12:
            best, best_cost = np.c_[c, r], cost
        depth = np.linalg.norm(x[:, None] - c[None], axis=-1) - r[None]
        new = depth.argmin(1)
        if np.array_equal(new, assign):
            break
        assign = new
    return best


def _grow_to_cover(spheres: np.ndarray, x: np.ndarray, padding: float) -> np.ndarray:
    c, r = spheres[:, :3], spheres[:, 3].copy()
    depth = np.linalg.norm(x[:, None] - c[None], axis=-1) - r[None]
    out = depth.min(1) > 0
    if out.any():
        k = depth[out].argmin(1)
        need = np.linalg.norm(x[out] - c[k], axis=1)
        np.maximum.at(r, k, need)
    return np.c_[c, r + padding]


def evaluate_link(
    spheres: np.ndarray, hulls: list[Hull], n: int, rng: np.random.Generator, link: str
) -> LinkSphereReport:
    """Protrusion and coverage on fresh surface samples; volume excess by Monte Carlo."""
    x = _surface(hulls, n, rng)
    depth = (np.linalg.norm(x[:, None] - spheres[None, :, :3], axis=-1) - spheres[None, :, 3]).min(1)
    lo = np.minimum((spheres[:, :3] - spheres[:, 3:]).min(0), np.concatenate([h.vertices for h in hulls]).min(0))
    hi = np.maximum((spheres[:, :3] + spheres[:, 3:]).max(0), np.concatenate([h.vertices for h in hulls]).max(0))
    m = lo + rng.random((200_000, 3)) * (hi - lo)
    in_sph = (np.linalg.norm(m[:, None] - spheres[None, :, :3], axis=-1) < spheres[None, :, 3]).any(1)
    in_hull = np.zeros(len(m), dtype=bool)
    for h in hulls:  # only the samples inside a hull's box (widened past rounding) can be inside the hull
        near = np.flatnonzero(np.all((m >= h.vertices.min(0) - 1e-9) & (m <= h.vertices.max(0) + 1e-9), axis=1))
        in_hull[near] |= h.contains(m[near])
    return LinkSphereReport(
        link=link,
        count=len(spheres),
        max_protrusion_mm=float(max(depth.max(), 0.0) * 1000.0),
        coverage=float((depth <= 0).mean()),
        volume_excess=float((in_sph.sum() - in_hull.sum()) / max(in_hull.sum(), 1)),
    )


def fit_link_spheres(urdf_model, config: SphereFitConfig | None = None, progress: bool = False) -> SphereFitResult:
    cfg = config or SphereFitConfig()
    rng = np.random.default_rng(cfg.seed)
    hulls = link_hulls(urdf_model)
    if not hulls:
        raise RobotModelError(
            "the URDF has no collision geometry: conservative spheres are fitted to its <collision> elements"
        )
    if cfg.budget < len(hulls):
        raise SphereFitError(f"a budget of {cfg.budget} spheres cannot cover {len(hulls)} links")
    samples = {}
    for link, hs in hulls.items():
        vol = np.concatenate([h.sample_volume(max(1, cfg.fit_samples // (3 * len(hs))), rng) for h in hs])
        samples[link] = np.concatenate([_surface(hs, 2 * cfg.fit_samples // 3, rng), vol])
    volume = {link: UnionVolume(hs, rng) for link, hs in hulls.items()}
    fits = {link: {1: fit_k(x, 1, cfg.iterations, rng, volume[link])} for link, x in samples.items()}
    from tqdm import tqdm

    counts = {link: 1 for link in hulls}
    saturated: set[str] = set()  # links where one more sphere no longer lowers the volume
    # the bar counts the budget's spheres (with an ETA); it ends early where every link saturates
    bar = tqdm(total=cfg.budget, unit="steps", desc="spheres", disable=not progress)
    try:  # closed before a Ctrl-C's message, which is then the last line
        for _ in range(cfg.budget - len(hulls)):
            gains = {}
            for link, k in counts.items():
                if k < cfg.max_per_link and link not in saturated:
                    if k + 1 not in fits[link]:
                        fits[link][k + 1] = fit_k(samples[link], k + 1, cfg.iterations, rng, volume[link])
                    gains[link] = volume[link](fits[link][k]) - volume[link](fits[link][k + 1])
                    if gains[link] <= 0:
                        saturated.add(link)
            gains = {k: v for k, v in gains.items() if v > 0}
            if not gains:
                break
            best = max(gains, key=gains.get)
            counts[best] += 1
            bar.update()
            bar.set_postfix_str(f"{sum(counts.values())} spheres, +1 on {best}")
        bar.total = bar.n + len(hulls)  # growing and checking each link's spheres: the last steps
        bar.refresh()
        spheres, reports = {}, []
        for link, hs in hulls.items():
            s = _grow_to_cover(fits[link][counts[link]], _surface(hs, cfg.check_samples, rng), cfg.padding)
            spheres[link] = s
            reports.append(evaluate_link(s, hs, cfg.report_samples, rng, link))
            bar.update()
    finally:
        bar.close()
    return SphereFitResult(spheres=spheres, reports=reports)


def evaluate_spheres(
    urdf_model, spheres: dict[str, np.ndarray], n: int = 30000, seed: int = 1
) -> list[LinkSphereReport]:
    """Reports for any sphere set (e.g. the cuRobo reference) against this robot's hulls."""
    rng = np.random.default_rng(seed)
    hulls = link_hulls(urdf_model)
    out = []
    for link, hs in hulls.items():
        if link not in spheres:
            out.append(LinkSphereReport(link, 0, float("inf"), 0.0, -1.0))
            continue
        out.append(evaluate_link(spheres[link], hs, n, rng, link))
    return out
