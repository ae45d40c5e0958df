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
    """Along the horizon's states ``x_0 .. x_{H-1}``, per term ``t`` (0: the self term, ``1 + c``: cloud
    ``c``): ``phi (T, H)``, the field's raw gradient ``grad (T, H, n)``, ``index (T, H)`` of the deciding
    point in its own cloud (SELF / FAR), ``far (T, H)``: certified beyond the truncation it was asked with
    (then ``phi`` is that truncation and the gradient 0), and ``lead (T, H)``: the term deciding eq. 4 at
    that state (none where every term is far)."""

    phi: np.ndarray
    grad: np.ndarray
    index: np.ndarray
    far: np.ndarray
    lead: np.ndarray


def term_rows(field, xbar: np.ndarray, clouds: list, tau: float, tau_other: np.ndarray) -> TermRows:
    """``xbar (H, n)``, ``clouds``: per cloud an ``(N, dim)`` float32 array or None (nothing seen) ->
    ``TermRows`` with ``T = 1 + len(clouds)``.

    One query of eq. 4 over the self term and every cloud at the truncation ``tau`` gives, per state, the
    leading term and its value (exactly the single-row controller's). The other terms are asked only for
    what their rows need, each at its own ``tau_other (T,)``: the self term alone (one network row a
    state), and each cloud, without the self term, at the states it does not lead -- and only where eq. 4's
    minimum is below that truncation (every term is at least the minimum). Asking every cloud
    at ``tau`` made a Panda step ~3x dearer near the table (the table's 8 257 points have loose bounds
    out to 0.35 rad); a non-leading term's row is inactive beyond ``tau_other`` (control/mpc.py)."""
    H, n = xbar.shape
    T = 1 + len(clouds)
    phi, grad = np.zeros((T, H)), np.zeros((T, H, n))
    index, far, lead = np.full((T, H), FAR, dtype=np.int64), np.ones((T, H), bool), np.zeros((T, H), bool)
    x32 = xbar.astype(np.float32)
    phi[:] = np.asarray(tau_other, np.float64)[:, None]
    sizes = np.array([0 if c is None else len(c) for c in clouds], dtype=np.int64)
    start = np.concatenate([[0], np.cumsum(sizes)])
    union = np.concatenate([c for c in clouds if c is not None]) if sizes.sum() else None
    r = field.query(x32, union, grad=True, max_distance=tau)
    idx = np.asarray(r.index)
    # the leading term: 0 where the self term decides, 1 + c where a point of cloud c does, none where FAR
    t_lead = np.where(idx == SELF, 0, 1 + np.searchsorted(start, np.maximum(idx, 0), side="right") - 1)
    k = np.flatnonzero(idx != FAR)
    lead[t_lead[k], k] = True
    phi[t_lead[k], k] = np.asarray(r.distance, np.float64)[k]
    grad[t_lead[k], k] = np.asarray(r.gradient, np.float64)[k]
    index[t_lead[k], k] = np.where(
        idx[k] == SELF, SELF, idx[k] - start[np.maximum(t_lead[k] - 1, 0)]
    )  # into its own cloud
    far[t_lead[k], k] = False
    least = np.asarray(r.distance, np.float64)  # every term is at least eq. 4's minimum (tau where FAR)
    for t, cloud in enumerate([None, *clouds]):
        tt = float(tau_other[t])
        ks = np.flatnonzero(~lead[t] & (least < tt))  # elsewhere the term is certified beyond tt: far, not asked
        if ks.size == 0 or (t > 0 and cloud is None):
            continue
        o = field.query(x32[ks], cloud, grad=True, max_distance=tt, self_term=t == 0)
        oi = np.asarray(o.index)
        index[t, ks], far[t, ks] = oi, oi == FAR
        # a truncated answer comes back as float32(tt), just below tt in float64: it keeps tt itself
        phi[t, ks] = np.where(oi == FAR, tt, np.asarray(o.distance, np.float64))
        grad[t, ks] = np.asarray(o.gradient, np.float64)
    return TermRows(phi, grad, index, far, lead)


@dataclass(frozen=True)
class MinimaRows:
    """Rows for the further minima of each cloud (``nearby_minima``), ``E = count * len(clouds)`` of them,
    cloud-major: ``phi (E, H)``, ``grad (E, H, n)``, ``far (E, H)`` (nothing within the truncation: the
    row is inactive) and ``term (E,)``, the barrier term each belongs to (``1 + c`` for cloud ``c``)."""

    phi: np.ndarray
    grad: np.ndarray
    far: np.ndarray
    term: np.ndarray


def nearby_minima(
    field,
    xbar: np.ndarray,
    clouds: list,
    terms: TermRows,
    tau_other: np.ndarray,
    separation: float,
    count: int,
    states: int | None = None,
) -> MinimaRows:
    """Per cloud and state ``x_k`` where the cloud's term is within ``tau_other``: the minima of the
    cloud's points away from the one deciding it -- ``count`` more, each the deciding point of the cloud
    without every point within ``separation`` (m) of those already taken.

    Why: a cloud's term is itself a minimum over its points. Where the arm faces an obstacle's face or
    edge, points a few cm apart decide in turn with gradients up to 90 degrees apart, and one row on the
    minimum walks the arm into the next one: the deciding point's own row is met while the next point's
    value falls fast, with every QP solved (docs/control.md, "Rules"). A row per
    separated minimum keeps them all in the problem (control/mpc.py gives each a non-leading term's row
    with its cloud's closing speed).
    ``DistanceField.minima`` asks them all in one pass (each network row evaluated once per state).
    ``states``: only ``x_0 .. x_{states-1}`` get rows (None: all; control/mpc.py ``minima_ahead``)."""
    H, n = xbar.shape
    E = count * len(clouds)
    phi = np.zeros((E, H))
    grad = np.zeros((E, H, n))
    far = np.ones((E, H), bool)
    term = np.repeat(np.arange(1, 1 + len(clouds)), count)
    for c, cloud in enumerate(clouds):
        t, rows = 1 + c, slice(c * count, (c + 1) * count)
        tt = float(tau_other[t])
        phi[rows] = tt
        ks = np.flatnonzero(~terms.far[t] & (terms.phi[t] < tt) & (terms.index[t] >= 0))
        if states is not None:
            ks = ks[ks < states]
        if count == 0 or cloud is None or ks.size == 0:
            continue
        m = field.minima(xbar[ks].astype(np.float32), cloud, cloud[terms.index[t, ks]], separation, count, tt)
        found = (m.index >= 0).T  # (count, K)
        phi[rows, ks] = np.where(found, m.distance.T.astype(np.float64), tt)
        grad[rows, ks] = np.where(found[..., None], np.transpose(m.gradient, (1, 0, 2)).astype(np.float64), 0.0)
        far[rows, ks] = ~found
    return MinimaRows(phi, grad, far, term)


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

    def update(self, q: np.ndarray, phi: np.ndarray, grad: np.ndarray, far: np.ndarray) -> np.ndarray:
        """``q (n,)`` measured, ``phi (T,)``, ``grad (T, n)`` (the model of ``phi``'s change by the robot's
        motion) and ``far (T,)`` (beyond the truncation) there -> ``rho (T,)``."""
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
        self._last = (q.copy(), phi.copy(), grad.copy(), far.copy())
        return self.rho
