"""The MPC's geometric screen: at the measured state, a certified lower bound of every barrier term from
the sphere model alone, and the points of each cloud that a truncated query can need (docs/control.md,
"Geometry first").

- A cloud's term is at least ``LB_c = min_s clearance_s / lip_s`` over the moving spheres: every point's
  certified bound is at least its gap over the sphere's global speed bound, and the field's value of a
  point is at least that bound (docs/query.md, "Certified lower bound" and rule 3). Where ``LB_c >= tau``
  the term is beyond its truncation and no query is asked.
- The self term is at least ``min(lim, min_k gap_k / pair_lip_k)``, ``lim`` the distance to the nearest
  joint-limit face: the field clamps its self term into that interval (field/rules/self_bounds.py).
- The self term is exactly ``lim`` where every pair's bound is at least ``lim``: the field clamps it into
  ``[min(lim, pairs), lim]``, one point then, with the face's normal as its gradient. Near a joint limit
  and far from self-collision (most steps of a run that folds the arm) it needs no query.
- A term that does not change between steps (the self term; a cloud whose content is the last step's) is
  at least its last answer less the joint motion since (``remember``): the distance is 1-Lipschitz in q
  (the field approximates that distance), so a term found far stays far for a while without a query.
- A point farther than ``r_s + tau lip_s`` from every moving sphere's centre has a bound above ``tau``, so
  a query truncated at ``tau`` answers the same without it: only the others are passed (``near``), and a
  query near the table costs its rows, not a pass over the table's 8 257 points.

Each cloud's proximity structure (geometry/proximity.py) is kept while the cloud is the same array
content (a cell's static map: ~30 us to compare against ~3 ms to rebuild at 8 257 points); any other
cloud is rebuilt at the step it comes (~0.3 ms at 1 800 points).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..field.rules.culling import GAP_TOL
from ..geometry.proximity import RINGS, CloudProximity
from ..planning.sphere_checks import SphereChecks
from ..planning.verify import PROTRUSION

# m taken off every gap and added to every reach of ``near``: the field computes its bounds in float32, these
# in float64 (their difference is far below it)
SLACK = 1e-3


@dataclass(frozen=True)
class ScreenAnswer:
    """``lower (T,)``: a certified lower bound of each term (0: the self term, ``1 + c``: cloud ``c``; inf
    for a cloud with nothing seen), per cloud ``subset``: the indices of its points a query truncated at
    its term's ``tau`` can need (None where the term is beyond it or nothing is seen), and ``face``: where
    the self term is the distance to a joint-limit face exactly, ``(value, gradient (n,))``, else None."""

    lower: np.ndarray
    subset: list
    face: tuple | None = None


class Screen:
    """The screen for one robot; ``fixed_links`` as the field's (the mount's spheres are checked only then)."""

    def __init__(self, robot, fixed_links: bool = False) -> None:
        self.robot, self.fixed_links = robot, bool(fixed_links)
        self._empty = SphereChecks(robot, None, fixed_links=fixed_links)
        model = self._empty.model
        self._checked = np.flatnonzero(model.checked)
        self._lip = model.lip[self._checked]
        self._radius = robot.sphere_radius.numpy().astype(np.float64)[self._checked]
        self._pair_lip = model.pair_lip
        self._lower_q, self._upper_q = model.lower, model.upper
        self._kept: list = []  # per cloud slot: the SphereChecks of the last cloud seen there
        self._answers: dict = {}  # term -> (q, a lower bound of the term there) of its last answer
        self._known: dict = {}  # slot -> (cloud, same as the kept one): ``changed``'s answer this step

    def reset(self) -> None:
        self._kept = []
        self._answers = {}
        self._known = {}

    def remember(self, t: int, q: np.ndarray, value: float) -> None:
        """Term ``t``'s answer at ``q``: its value, or the truncation where it came back beyond it."""
        self._answers[t] = (q.copy(), float(value))

    def _since(self, t: int, q: np.ndarray) -> float:
        """The bound term ``t``'s last answer gives at ``q`` (-inf where there is none)."""
        kept = self._answers.get(t)
        return -np.inf if kept is None else kept[1] - float(np.linalg.norm(q - kept[0]))

    def warm(self) -> None:
        """One screen of a one-point cloud at the middle of the limits: loads the compiled kernels it calls
        (from numba's cache), so that the first step does not pay for them."""
        q = 0.5 * (self._lower_q + self._upper_q)
        dim = self.robot.workspace_dim
        self.bounds(q, [np.zeros((1, dim), np.float32)], np.full(2, 1e3))
        self.reset()

    def changed(self, clouds: list) -> np.ndarray:
        """``(T,)`` bool: per term, whether it may have moved since the last step -- a cloud whose content is
        not the last step's (or that had none); the self term never does."""
        out = np.zeros(1 + len(clouds), bool)
        self._known = {}
        for c, cloud in enumerate(clouds):
            kept = self._kept[c] if c < len(self._kept) else None
            same = cloud is not None and kept is not None and kept.proximity.matches(cloud)
            self._known[c] = (cloud, same)  # ``bounds`` this step reads it: the cloud is hashed once
            out[1 + c] = cloud is not None and not same
        return out

    def _checks_for(self, slot: int, cloud: np.ndarray) -> SphereChecks:
        while len(self._kept) <= slot:
            self._kept.append(None)
        kept = self._kept[slot]
        known = self._known.pop(slot, None)
        same = known[1] if known is not None and known[0] is cloud else None
        if same is None:
            same = kept is not None and kept.proximity.matches(cloud)
        if not same:
            kept = self._kept[slot] = SphereChecks(self.robot, CloudProximity(cloud), fixed_links=self.fixed_links)
        return kept

    def bounds(self, q: np.ndarray, clouds: list, tau: np.ndarray) -> ScreenAnswer:
        """``q (n,)``, ``clouds`` per cloud ``(N, dim)`` float32 or None, ``tau (T,)`` -> ``ScreenAnswer``."""
        T = 1 + len(clouds)
        lower = np.full(T, np.inf)
        subset: list = [None] * len(clouds)
        lim = float(np.min(np.minimum(q - self._lower_q, self._upper_q - q)))  # < 0 outside the limits
        pair_gap = None
        inside = lim >= 0
        for c, cloud in enumerate(clouds):
            if cloud is None:
                continue
            t = 1 + c
            before = self._kept[c] if c < len(self._kept) else None
            checks = self._checks_for(c, cloud)
            if checks is not before:  # another cloud: its last answer says nothing of this one
                self._answers.pop(t, None)
            last = self._since(t, q)
            if last >= tau[t]:
                lower[t] = last
                continue
            # gaps exact up to the structure's own reach (its distance map): a ring search beyond it costs
            # more than the queries it saves (planar2's tip moves 6.7 m per rad); a gap beyond it counts as
            # that reach, a lower bound, so the screen only dismisses less
            need = min(float(tau[t] * self._lip.max()), RINGS * checks.proximity.grid.cell)
            gaps = checks.gaps(q, need) if inside else None
            if gaps is None:  # outside the joint limits: nothing is certified, every point may be needed
                lower[t] = 0.0
                subset[c] = np.arange(len(cloud))
                continue
            pair_gap = gaps.pair_gap
            clear = gaps.gap[self._checked] + PROTRUSION - SLACK
            with np.errstate(divide="ignore"):
                each = np.where(self._lip > 0, clear / self._lip, np.inf)
            # a sphere holding a point bounds the term from above only (docs/query.md, "Certified signs")
            lower[t] = max(last, -np.inf if (clear <= 0).any() else float(each.min()))
            if lower[t] < tau[t]:
                reach = self._radius + tau[t] * self._lip + SLACK
                subset[c] = checks.proximity.near(gaps.centres[self._checked], reach)
        if not inside:
            lower[0] = -np.inf
        elif self._since(0, q) >= tau[0]:
            lower[0] = self._since(0, q)
        else:
            if pair_gap is None:
                gaps = self._empty.gaps(q, 0.0)
                pair_gap = gaps.pair_gap
            gap = pair_gap + 2 * PROTRUSION - GAP_TOL - SLACK
            with np.errstate(divide="ignore"):
                pairs = np.where(self._pair_lip > 0, gap / self._pair_lip, np.inf)
            # the bound holds where every pair is clear by GAP_TOL (field/rules/self_bounds.py); else none
            pair_bound = float(pairs.min()) if len(pairs) else np.inf
            lower[0] = -np.inf if (gap <= 0).any() else min(lim, pair_bound)
            if lower[0] == lim and lim < tau[0]:  # the interval is the one point lim: the face decides
                return ScreenAnswer(lower, subset, (lim, self._face_gradient(q)))
            lower[0] = max(lower[0], self._since(0, q))
        return ScreenAnswer(lower, subset)

    def _face_gradient(self, q: np.ndarray) -> np.ndarray:
        """The gradient of the distance to the nearest joint-limit face: +e_j at a lower limit, -e_j at an
        upper one."""
        low, high = q - self._lower_q, self._upper_q - q
        j = int(np.argmin(np.minimum(low, high)))
        g = np.zeros(len(q))
        g[j] = 1.0 if low[j] <= high[j] else -1.0
        return g
