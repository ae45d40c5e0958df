"""The safe MPC's look-ahead (``SafeMPC(lookahead=...)``): the choice between passing a moving obstacle and
waiting for it, made outside the QP, over the obstacle's whole passage.

Why: the QP's rows are linearised about its last plan, so it chooses between passing in front of an
obstacle and yielding to it by what is cheapest to first order over its horizon. Where yielding leads
into a corner (the arm pushed into its own fold or a joint limit while the obstacle keeps coming), no
horizon up to 1 s sees it in time: planar2's run 23 at H = 50 collided in 3 of 10 perturbed replays with
the shipped controller, and every repair inside the QP (an exact solver, the obstacle's true motion in
the rows, two linearisations) left it cornered (docs/control.md, "Run 23 at H = 50"). A sampled choice
with a 0.5 s look-ahead was no better (greedy: safe for 0.5 s, cornered after); over 2 s, the time the
obstacle takes to pass, it was free in 10 of 10 (docs/control.md, "The look-ahead").

What it does, every ``every`` steps (the choice is held in between):
- each cloud's motion is estimated from its centroid (``CloudMotion``: a straight-line fit over the last
  ``window`` frames; a static map's is ~0), and the cloud predicted at ``t`` as moved by ``v t``;
- candidate motions over ``horizon_s``, each a detour and then the straight line to the goal (the
  reference's last state) at the speed limit: no detour (the straight line), standing still throughout,
  standing still for half the look-ahead, what is left of the detour chosen last, and ``candidates``
  detours drawn at random (a constant velocity uniform in the velocity box, held for a time uniform in
  the look-ahead; seeded by ``reset``), each held to the joint limits;
- each candidate's states every ``sample_s`` are asked eq. 4 against the clouds as predicted then, in
  time order, one query a sample for the candidates not yet in contact (``_survival``);
- if the straight line to the goal keeps ``phi >= gamma`` throughout, or standing still does (the
  obstacle is in the way but does not come at the arm), the reference is left as given (the shipped
  controller, whose barrier follows an obstacle out of the way); otherwise the reference becomes the
  safe candidate that reaches the goal first, as states along it over the QP's horizon (where none is
  safe, the one that meets the obstacle last), until its detour ends. (Constant velocities ranked
  by where they end took planar2's arm away from a slow square and missed the goal; a detour followed
  by the way to the goal ranks the waiting and the passing by when they arrive. Intervening wherever
  the straight line was blocked missed 13 of the first 54 goals of planar2's table at H = 1: the
  obstacle is across the way in every run by construction, and the QP's barrier follows it out in time
  where it does not come at the arm.)
The choice is made in the step that is due, though it costs ~0.3 s on the Panda: made on a worker
thread and taken 0.1 s later, the detour chosen from where the arm was is followed from where it is, and
planar2's table at H = 1 had two runs colliding (docs/control.md, "The cost in time, and on a thread").
It only chooses where the QP is asked to go: every barrier row of the QP stays as it is, so the
controller's safety is the QP's, never the look-ahead's (a wrong motion estimate costs progress, not a
row).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

WINDOW = 20  # frames the centroid fit spans (0.2 s at 100 Hz): a depth camera's dropout moves a centroid by ~1 cm a frame
MIN_FRAMES = 3  # frames before a cloud's velocity is trusted (until then it is taken as static)
STILL_SPEED = 1e-3  # m/s: a cloud slower is predicted where it is (a static map's fit is ~1e-31, rounding, not 0; 2 mm over 2 s is below a camera's noise)


class CloudMotion:
    """Per cloud, its velocity (m/s) from a least-squares straight line through its centroids over the
    last ``window`` frames; a cloud that is empty (nothing seen) forgets its history."""

    def __init__(self, dt: float, window: int = WINDOW) -> None:
        self.dt, self.window = dt, window
        self.reset()

    def reset(self) -> None:
        self._history: list[list[np.ndarray]] = []

    def update(self, clouds: list) -> list:
        """``clouds``: per cloud ``(N, dim)`` or None -> per cloud ``v (dim,)`` (zeros until ``MIN_FRAMES``
        frames), or None where nothing is seen."""
        if len(self._history) != len(clouds):
            self._history = [[] for _ in clouds]
        out = []
        for hist, cloud in zip(self._history, clouds):
            if cloud is None or len(cloud) == 0:
                hist.clear()
                out.append(None)
                continue
            hist.append(np.asarray(cloud, np.float64).mean(0))
            del hist[: -self.window]
            out.append(_slope(np.array(hist), self.dt) if len(hist) >= MIN_FRAMES else np.zeros(cloud.shape[1]))
        return out


def _slope(c: np.ndarray, dt: float) -> np.ndarray:
    """``c (F, dim)`` centroids one ``dt`` apart -> the least-squares velocity ``(dim,)``."""
    t = dt * np.arange(len(c))
    t = t - t.mean()
    return (t @ (c - c.mean(0))) / (t @ t)


@dataclass(frozen=True)
class LookaheadChoice:
    """What the last choice was: ``kept`` (the reference left as given), ``safe`` (the motion it stands for
    -- the straight line where kept, else the chosen detour -- kept ``phi >= gamma`` over the look-ahead),
    ``worst`` (that motion's smallest predicted ``phi``, rad, over the samples asked: a motion is not asked
    past its first contact)."""

    kept: bool
    safe: bool
    worst: float


class Lookahead:
    """The look-ahead for one controller (module doc). ``lower, upper, u_max (n,)``; times in s."""

    def __init__(self, field, dt: float, horizon: int, lower: np.ndarray, upper: np.ndarray, u_max: np.ndarray, gamma: float,
                 horizon_s: float, candidates: int = 64, every: int = 10, sample_s: float = 0.1, seed: int = 0) -> None:
        self.field, self.dt, self.H, self.gamma = field, dt, horizon, gamma
        self.lower, self.upper, self.u_max = lower, upper, u_max
        self.every, self.candidates, self.seed, self.horizon_s = every, candidates, seed, horizon_s
        self.times = np.arange(1, int(round(horizon_s / sample_s)) + 1) * sample_s  # (T,) s ahead
        self.tau = gamma + 0.02  # answers above it only need to be known to be above gamma (0.1: the same choices, 1.4x the time on the Panda)
        self.motion = CloudMotion(dt)
        self.reset()

    def reset(self) -> None:
        self.motion.reset()
        self._rng = np.random.default_rng(self.seed)
        self._step = 0
        self._held: tuple | None = None  # the chosen detour: velocity (n,) and the seconds of it left (None: the reference kept)
        self.last: LookaheadChoice | None = None
        self.changed = 0  # choices that replaced the reference, since reset

    def reference(self, q: np.ndarray, ref: np.ndarray, clouds: list) -> np.ndarray:
        """``q (n,)``, ``ref (H, n)`` as the controller was given it, ``clouds`` as it received them ->
        the ``(H, n)`` reference its QP tracks this step."""
        velocities = self.motion.update(clouds)
        due = self._step % self.every == 0
        self._step += 1
        seen = [(c, v) for c, v in zip(clouds, velocities) if c is not None]
        if not seen:
            self._held = None
            return ref
        if due:
            self._held = self._choose(q, ref[-1], seen)
        elif self._held is not None:
            self._held = (self._held[0], self._held[1] - self.dt)
        if self._held is None or self._held[1] <= 0:
            return ref
        return self._paths(q, ref[-1], self._held[0][None], np.array([self._held[1]]), self.dt * np.arange(1, self.H + 1))[0]

    def _paths(self, q: np.ndarray, goal: np.ndarray, u: np.ndarray, detour: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Per candidate ``u (C, n)`` held for ``detour (C,)`` s (within the joint limits), then the
        straight line to ``goal`` at the speed limit: the states at times ``t (T,)`` -> ``(C, T, n)``."""
        turn = self._turns(q, u, detour)
        X = np.clip(q + np.minimum(t[None, :], detour[:, None])[..., None] * u[:, None, :], self.lower, self.upper)
        reach = np.maximum(np.max(np.abs(goal - turn) / self.u_max, axis=1), 1e-9)  # (C,) s from there to the goal
        frac = np.clip((t[None, :] - detour[:, None]) / reach[:, None], 0.0, 1.0)[..., None]
        return np.where((t[None, :] > detour[:, None])[..., None], turn[:, None] + frac * (goal - turn)[:, None], X)

    def _turns(self, q: np.ndarray, u: np.ndarray, detour: np.ndarray) -> np.ndarray:
        """``(C, n)``: where each detour ends (held to the joint limits)."""
        return np.clip(q + detour[:, None] * u, self.lower, self.upper)

    def _choose(self, q: np.ndarray, goal: np.ndarray, seen: list) -> tuple | None:
        n, C = len(q), self.candidates
        # the straight line; standing still throughout; a wait of half the look-ahead; random detours
        u = np.concatenate([np.zeros((3, n)), self._rng.uniform(-1, 1, (C, n)) * self.u_max])
        detour = np.concatenate([[0.0, self.horizon_s, self.horizon_s / 2], self._rng.uniform(0, self.horizon_s, C)])
        if self._held is not None:  # the detour chosen last, what is left of it
            u, detour = np.vstack([u, self._held[0]]), np.append(detour, max(self._held[1] - self.dt, 0.0))
        X = self._paths(q, goal, u, detour, self.times)  # (C', T, n)
        clear, worst = self._survival(X, seen)
        safe = clear == len(self.times)
        if safe[0] or safe[1]:  # the way is clear, or the obstacle does not come to the arm: the QP's own barrier
            self.last = LookaheadChoice(True, bool(safe[0]), float(worst[0]))
            return None
        arrival = detour + np.max(np.abs(goal - self._turns(q, u, detour)) / self.u_max, axis=1)  # s to the goal along each
        # none safe: the one that meets the obstacle last (the QP's barrier has the longest to act, and the
        # next choice, 0.1 s on, looks again), the larger smallest phi among those
        i = int(np.argmin(np.where(safe, arrival, np.inf))) if safe.any() else int(np.lexsort((-worst, -clear))[0])
        self.last = LookaheadChoice(False, bool(safe[i]), float(worst[i]))
        self.changed += 1
        return u[i], float(detour[i])

    def _survival(self, X: np.ndarray, seen: list) -> tuple[np.ndarray, np.ndarray]:
        """``X (C, T, n)`` at ``self.times`` -> per candidate ``clear (C,)``, how many leading samples keep
        ``phi >= gamma`` (``T``: all of them), and ``worst (C,)``, its smallest ``phi`` over the samples
        asked (truncated at ``tau``). The samples are asked in time order, one query a sample: the
        candidates still clear at every state (self term on) against one cloud, the still clouds and the
        moving ones as predicted then; a candidate is not asked again once it meets the obstacle. (Asking
        every state as one batch, each against its own copy of the clouds, cost ~2 s a choice on the Panda:
        per-state clouds are beyond the reach filter, and candidates were asked long past their first
        contact.)"""
        C, T, _ = X.shape
        empty = np.zeros((0, seen[0][0].shape[1]), np.float32)
        still = [c for c, v in seen if np.linalg.norm(v) < STILL_SPEED]
        moving = [(c, v) for c, v in seen if np.linalg.norm(v) >= STILL_SPEED]
        fixed = np.concatenate([empty, *still]).astype(np.float32)
        cloud = np.concatenate([empty, *(c for c, _ in moving)]).astype(np.float32)
        vel = np.concatenate([empty, *(np.broadcast_to(v, c.shape) for c, v in moving)]).astype(np.float32)
        clear = np.full(C, T)
        worst = np.full(C, np.inf)
        alive = np.arange(C)
        for j in range(T):
            if alive.size == 0:
                break
            points = np.concatenate([fixed, cloud + np.float32(self.times[j]) * vel])
            phi = np.asarray(self.field.query(X[alive, j].astype(np.float32), points if len(points) else None, grad=False,
                                              max_distance=self.tau).distance, np.float64)
            worst[alive] = np.minimum(worst[alive], phi)
            hit = phi < self.gamma
            clear[alive[hit]] = j
            alive = alive[~hit]
        return clear, worst
