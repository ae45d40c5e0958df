"""The safe MPC's barrier terms (control/mpc.py): one barrier per term of eq. 4 that can decide the
distance -- the self term (self-collision and joint limits) and each cloud the controller is given --
each with its own rows, closing speed and deciding point.

Why per term: eq. 4 is a minimum, and a single row on the minimum follows whichever term is smallest
now. Where two terms are close (the arm between a table and a box, or a box near a pose where the arm
nearly folds onto itself), the row walks the robot away from one term towards the other, and the next
step the other term decides, so the robot loses distance with every QP solved (docs/control.md, "Rules").
A row per term keeps all of them in the problem at once.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..field.rules.composite import FAR, SELF

SELF_TERM = -1  # MPCInfo.cloud when the self term decides


@dataclass(frozen=True)
class TermRows:
    """At the measured state, per term ``t`` (0: the self term, ``1 + c``: cloud ``c``): ``phi (T,)``, the
    field's raw gradient ``grad (T, n)``, ``index (T,)`` of the deciding point in its own cloud (SELF /
    FAR), ``far (T,)``: certified beyond the term's truncation (then ``phi`` is that truncation and the
    gradient 0), ``lead (T,)``: the term deciding eq. 4 (none where every term is far), ``asked``: the
    field queries it took, and ``points``: per cloud the points it was asked over (the screen's subset;
    None where it was not asked) with ``subset`` their indices in the cloud."""

    phi: np.ndarray
    grad: np.ndarray
    index: np.ndarray
    far: np.ndarray
    lead: np.ndarray
    asked: int
    points: list
    subset: list


def term_rows(
    field, q: np.ndarray, clouds: list, tau: np.ndarray, screen, self_truncation: float | None = None
) -> TermRows:
    """``q (n,)``, ``clouds``: per cloud an ``(N, dim)`` float32 array or None (nothing seen), ``tau (T,)``
    each term's truncation, ``screen`` (control/screen.py), ``self_truncation``: what the self term is
    asked with where it is asked (at least ``tau[0]``) -> ``TermRows`` with ``T = 1 + len(clouds)``.

    The screen's certified bounds dismiss every term beyond its truncation (no query: the common step far
    from everything). Each other term is asked alone at its own truncation -- the self term as
    ``query(q)``, a cloud over the points the screen kept as ``query(q, points, self_term=False)`` -- and
    the term with the smallest value leads (eq. 4 is the minimum over the terms)."""
    n = q.shape[0]
    T = 1 + len(clouds)
    tau = np.asarray(tau, np.float64)
    phi, grad = tau.copy(), np.zeros((T, n))
    index, far, lead = np.full(T, FAR, dtype=np.int64), np.ones(T, bool), np.zeros(T, bool)
    x32 = q[None].astype(np.float32)
    screened = screen.bounds(q, clouds, tau)
    points: list = [None] * len(clouds)
    asked = 0
    if screened.face is not None:  # the self term is a joint-limit face's distance, exactly (control/screen.py)
        phi[0], grad[0] = screened.face
        far[0], index[0] = False, SELF
    for t in range(T):
        tt = float(tau[t])
        if screened.lower[t] >= tt or (t == 0 and screened.face is not None):
            continue  # certified beyond tt (or nothing seen): far, not asked
        if t > 0:
            keep = screened.subset[t - 1]
            if keep is None or len(keep) == 0:
                continue
            points[t - 1] = np.ascontiguousarray(clouds[t - 1][keep])
        # the self term is one network row at any truncation: asked at the largest, so that its value (not
        # the truncation) is what the screen remembers and a far self term stays dismissed for longer
        ask = max(tt, self_truncation or tt) if t == 0 else tt
        o = field.query(x32, None if t == 0 else points[t - 1], grad=True, max_distance=ask, self_term=t == 0)
        asked += 1
        oi = int(np.asarray(o.index)[0])
        index[t] = oi if oi < 0 else int(screened.subset[t - 1][oi])  # into its own cloud
        # a truncated answer comes back as float32(ask), just below it in float64: it keeps ask itself
        value = ask if oi == FAR else float(np.asarray(o.distance, np.float64)[0])
        screen.remember(t, q, value)
        far[t] = value >= tt
        phi[t] = tt if far[t] else value
        grad[t] = 0.0 if far[t] else np.asarray(o.gradient, np.float64)[0]
        index[t] = FAR if far[t] else index[t]
    if not far.all():
        lead[int(np.argmin(np.where(far, np.inf, phi)))] = True
    return TermRows(phi, grad, index, far, lead, asked, points, screened.subset)


@dataclass(frozen=True)
class MinimaRows:
    """Rows for the further minima of each cloud at the measured state (``nearby_minima``), ``E = count *
    len(clouds)`` of them, cloud-major: ``phi (E,)``, ``grad (E, n)``, ``far (E,)`` (nothing within the
    truncation: the row is inactive) and ``term (E,)``, the barrier term each belongs to (``1 + c``)."""

    phi: np.ndarray
    grad: np.ndarray
    far: np.ndarray
    term: np.ndarray
    asked: int = 0  # field calls it took


def nearby_minima(
    field,
    q: np.ndarray,
    clouds: list,
    terms: TermRows,
    tau: np.ndarray,
    separation: float,
    count: int,
) -> MinimaRows:
    """Per cloud whose term is within its truncation ``tau[t]`` at ``q (n,)``: the minima of the cloud's
    points away from the one deciding it -- ``count`` more, each the deciding point of the cloud without
    every point within ``separation`` (m) of those already taken.

    Why: a cloud's term is itself a minimum over its points. Where the arm faces an obstacle's face or
    edge, points a few cm apart decide in turn with gradients up to 90 degrees apart, and one row on the
    minimum walks the arm into the next one. A row per separated minimum keeps them all in the problem
    (control/mpc.py gives each a non-leading term's row with its cloud's closing speed).
    ``DistanceField.minima`` asks them all in one pass (each network row evaluated once)."""
    n = q.shape[0]
    E = count * len(clouds)
    phi = np.zeros(E)
    grad = np.zeros((E, n))
    far = np.ones(E, bool)
    term = np.repeat(np.arange(1, 1 + len(clouds)), count)
    asked = 0
    for c, cloud in enumerate(clouds):
        t, rows = 1 + c, slice(c * count, (c + 1) * count)
        tt = float(tau[t])
        phi[rows] = tt
        if count == 0 or cloud is None or terms.far[t] or not terms.phi[t] < tt or terms.index[t] < 0:
            continue
        asked += 1
        kept = terms.points[c]  # the points the term was asked over: the others are beyond tt (the screen)
        m = field.minima(q[None].astype(np.float32), kept, cloud[terms.index[t]][None], separation, count, tt)
        found = m.index[0] >= 0  # (count,)
        phi[rows] = np.where(found, m.distance[0].astype(np.float64), tt)
        grad[rows] = np.where(found[:, None], m.gradient[0].astype(np.float64), 0.0)
        far[rows] = ~found
    return MinimaRows(phi, grad, far, term, asked)


def unit_directions(grad: np.ndarray) -> np.ndarray:
    """``grad (..., n)`` -> its direction (0 where shorter than 1e-3). ``phi`` is a distance, ``|grad phi|
    = 1`` wherever it is differentiable; the network's gradient points the right way more reliably than
    it is long (norms of 0.1 were met near obstacles, which made the barrier row unmeetable)."""
    norm = np.linalg.norm(grad, axis=-1, keepdims=True)
    return np.where(norm > 1e-3, grad / np.maximum(norm, 1e-12), 0.0)


class ClosingSpeed:
    """Per term, how fast it closes in on the robot in C-space, ``rho`` (rad/s, >= 0): the drop of ``phi``
    at the measured state from one step to the next that the robot's own motion does not explain,
    smoothed with weight ``smoothing`` for the newest estimate; 0 while the term is beyond its truncation.
    A static term keeps ``rho ~ 0`` beside a moving one.

    "Explain" is by the ``grad`` it is given: control/mpc.py gives the rows' unit directions, so that a
    gradient shorter than the rows assume (``phi`` rising slower than a row asks) counts as closing
    and the rows ask for it (tests/control/test_barrier.py)."""

    def __init__(self, dt: float, smoothing: float) -> None:
        self.dt, self.smoothing = dt, smoothing
        self.reset(0)

    def reset(self, terms: int) -> None:
        self.rho = np.zeros(terms)
        self._last: tuple | None = None  # q (n,), phi (T,), grad (T, n), far (T,)

    def current(self, terms: int) -> np.ndarray:
        """``rho (T,)`` as it stands, for ``terms`` terms (zeros where the count differs from the last
        step's: ``update`` then starts afresh)."""
        return self.rho if len(self.rho) == terms else np.zeros(terms)

    def entering(self, far: np.ndarray) -> np.ndarray:
        """``far (T,)`` now -> ``(T,)`` bool: the terms within their truncation now that were beyond it at
        the last ``update`` (none where there was no last update, or the number of terms changed)."""
        if self._last is None or len(self._last[3]) != len(far):
            return np.zeros(len(far), bool)
        return self._last[3] & ~far

    def update(
        self, q: np.ndarray, phi: np.ndarray, grad: np.ndarray, far: np.ndarray, entry: np.ndarray | None = None
    ) -> np.ndarray:
        """``q (n,)`` measured, ``phi (T,)``, ``grad (T, n)`` (the model of ``phi``'s change by the robot's
        motion) and ``far (T,)`` (beyond the truncation) there -> ``rho (T,)``. ``entry (T,)``: for the
        terms ``entering`` now, their closing speed measured at q (rad/s; NaN: none), their first estimate
        (a term's answers above its truncation are not known, so its drop since the last step is not)."""
        if len(phi) != len(self.rho):  # the number of clouds changed: the terms are not the same ones
            self.reset(len(phi))
        if self._last is not None:
            q0, phi0, g0, far0 = self._last
            own = 0.5 * np.einsum("tn,n->t", grad + g0, q - q0)  # what the robot's own motion explains
            closing = np.maximum(0.0, -((phi - phi0) - own) / self.dt)
            a = self.smoothing
            self.rho = np.where(~far & ~far0, (1 - a) * self.rho + a * closing, np.where(far, 0.0, self.rho))
        else:
            self.rho = np.where(far, 0.0, self.rho)
        if entry is not None:
            self.rho = np.where(~far & np.isfinite(entry), np.maximum(entry, 0.0), self.rho)
        self._last = (q.copy(), phi.copy(), grad.copy(), far.copy())
        return self.rho
