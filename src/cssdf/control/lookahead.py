"""The safe MPC's look-ahead (``SafeMPC(lookahead=...)``): the choice between passing a moving obstacle and
waiting for it, made outside the QP, over the obstacle's whole passage.

Why: the QP's rows are linearised about its last plan, so it chooses between passing in front of an
obstacle and yielding to it by what is cheapest to first order over its horizon. Where yielding leads
into a corner (the arm pushed into its own fold or a joint limit while the obstacle keeps coming), no
horizon up to 1 s sees it in time, and the repairs inside the QP (an exact solver, the obstacle's true
motion in the rows, two linearisations) left it cornered (docs/control.md, "Options measured and left
off"). A choice looking only 0.5 s ahead is as greedy as the QP (safe for 0.5 s, cornered after); over
2 s, the time the obstacle takes to pass, it is not (docs/control.md, "Rules": the look-ahead).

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
  controller, whose barrier follows an obstacle out of the way); these two are asked first, and the
  random detours only where both meet the obstacle (``_choose``: where nothing moves, standing still is
  one query of the state now); otherwise the reference becomes the
  safe candidate that reaches the goal first, as states along it over the QP's horizon (where none is
  safe, the one that meets the obstacle last), until its detour ends. (Constant velocities ranked
  by where they end took planar2's arm away from a slow square and missed the goal; a detour followed
  by the way to the goal ranks the waiting and the passing by when they arrive. Intervening wherever
  the straight line is blocked misses goals: the obstacle is across the way in every run by
  construction, and the QP's barrier follows it out in time where it does not come at the arm.)
The choice is made in the step that is due, not on a worker thread: taken 0.1 s later, the detour
chosen from where the arm was would be followed from where it is (docs/control.md, the look-ahead).
It only chooses where the QP is asked to go: every barrier row of the QP stays as it is, so the
controller's safety is the QP's, never the look-ahead's (a wrong motion estimate costs progress, not a
row).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ..groundtruth.bounds import kinematic_bounds

WINDOW = (
    20  # frames the centroid fit spans (0.2 s at 100 Hz): a depth camera's dropout moves a centroid by ~1 cm a frame
)
MIN_FRAMES = 3  # frames before a cloud's velocity is trusted (until then it is taken as static)
HELD_DEPTH = (
    1e-4  # m: a point this deep in a sphere is held whatever float32 rounding does (the field's own shell is 1e-5)
)
# steps a choice may go on past the one it began in; then it is finished in that step whatever the
# deadline: a choice spread over 10-20 steps on a loaded machine came too late and cornered runs
LATE_STEPS = 2
# m/s: a cloud slower is predicted where it is (a static map's fit is ~1e-31, rounding, not 0;
# 2 mm over 2 s is below a camera's noise)
STILL_SPEED = 1e-3
CLEAR_SLACK = 1e-3  # m added to the reach where a state counts as clear of a cloud: float32 kinematics and GAP_TOL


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
    """What the last choice was: ``kept`` (the reference left as given), ``motion`` (the motion that
    decided: ``"straight"`` the straight line to the goal, ``"still"`` standing still -- where kept, the
    first of the two found clear -- or ``"detour"`` the chosen one), ``safe`` (that motion kept ``phi >=
    gamma`` over the look-ahead), ``worst`` (its smallest predicted ``phi``, rad, over the samples asked,
    truncated at ``tau``: a motion is not asked past its first contact)."""

    kept: bool
    motion: str
    safe: bool
    worst: float


class Lookahead:
    """The look-ahead for one controller (module doc). ``lower, upper, u_max (n,)``; times in s."""

    def __init__(
        self,
        field,
        dt: float,
        horizon: int,
        lower: np.ndarray,
        upper: np.ndarray,
        u_max: np.ndarray,
        gamma: float,
        horizon_s: float,
        candidates: int = 64,
        every: int = 10,
        sample_s: float = 0.1,
        seed: int = 0,
    ) -> None:
        self.field, self.dt, self.H, self.gamma = field, dt, horizon, gamma
        self.lower, self.upper, self.u_max = lower, upper, u_max
        self.every, self.candidates, self.seed, self.horizon_s = every, candidates, seed, horizon_s
        self.times = np.arange(1, int(round(horizon_s / sample_s)) + 1) * sample_s  # (T,) s ahead
        # the truncation: only phi < gamma decides a sample, and a contact's value (below gamma) is exact
        # under it, so truncating at gamma leaves every choice as it is (150 captured Panda choices: the
        # same as at gamma + 0.02, with 0.7x the worst choice's time; docs/control.md)
        self.tau = gamma
        self._clear = _clear_reach(field, gamma)
        self._static_tree: tuple | None = None  # (the static map, its k-d tree): the same map every step
        self.motion = CloudMotion(dt)
        self.reset()

    def reset(self) -> None:
        self.motion.reset()
        self._rng = np.random.default_rng(self.seed)
        self._step = 0
        self._held: tuple | None = (
            None  # the chosen detour: velocity (n,) and the seconds of it left (None: the reference kept)
        )
        self.last: LookaheadChoice | None = None
        self.changed = 0  # choices that replaced the reference, since reset
        self.deferred = 0  # steps whose choice was paused at its time limit, since reset
        self.deferred_now = False  # the last step's was
        self._pending: tuple | None = None  # a choice under way (its generator) and the step it began in
        self._until: float | None = None
        self._seen: list = []
        self._due = False

    def reference(self, q: np.ndarray, ref: np.ndarray, clouds: list, until: float | None = None) -> np.ndarray:
        """``q (n,)``, ``ref (H, n)`` as the controller was given it, ``clouds`` as it received them ->
        the ``(H, n)`` reference its QP tracks this step: ``observe``, ``think`` and ``apply`` in turn."""
        self.observe(clouds)
        self.think(q, ref[-1], until)
        return self.apply(q, ref)

    def observe(self, clouds: list) -> None:
        """The step's clouds: their motion estimates, and the held detour one step on."""
        velocities = self.motion.update(clouds)
        self._due = self._step % self.every == 0
        self._step += 1
        self.deferred_now = False
        self._seen = [(c, v) for c, v in zip(clouds, velocities) if c is not None]
        if not self._seen:
            self._held, self._pending = None, None
        elif self._held is not None:
            self._held = (self._held[0], self._held[1] - self.dt)

    def think(self, q: np.ndarray, goal: np.ndarray, until: float | None = None) -> None:
        """Start the choice that is due (from ``q`` towards ``goal (n,)``), or go on with one under way, until
        ``until`` (``time.perf_counter()`` seconds; None: no limit). A choice still undecided then is
        paused and goes on at the next ``think`` (``deferred``), the last choice held meanwhile, for at most
        ``LATE_STEPS`` steps, then finished whatever the time; it is applied when it ends, for what is left
        of its detour."""
        self._until = until
        if not self._seen:
            return
        if self._due and self._pending is None:
            self._pending = (self._choose(q, goal, self._seen), self._step)
        if self._pending is not None:
            choice, since = self._pending
            if self._step - since >= LATE_STEPS:  # late enough: finished now, whatever the time
                self._until = None
            try:
                next(choice)
                self.deferred_now = True
                self.deferred += 1
            except StopIteration as done:
                self._pending = None
                late = (self._step - since) * self.dt  # s since the choice began
                self._held = None if done.value is None else (done.value[0], done.value[1] - late)

    def apply(self, q: np.ndarray, ref: np.ndarray) -> np.ndarray:
        """``ref (H, n)``, or the held detour from ``q`` as states over the QP's horizon while it lasts."""
        if self._held is None or self._held[1] <= 0:
            return ref
        return self._paths(
            q, ref[-1], self._held[0][None], np.array([self._held[1]]), self.dt * np.arange(1, self.H + 1)
        )[0]

    def _over(self) -> bool:
        return self._until is not None and time.perf_counter() > self._until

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

    def _choose(self, q: np.ndarray, goal: np.ndarray, seen: list):
        """A generator: it yields where the step's time is up and returns the choice (None: the reference kept;
        else the detour's velocity and duration)."""
        while self._over():
            yield
        n, C = len(q), self.candidates
        # the straight line; standing still throughout; a wait of half the look-ahead; random detours
        # (all drawn every choice, so the generator's stream does not depend on which were asked)
        u = np.concatenate([np.zeros((3, n)), self._rng.uniform(-1, 1, (C, n)) * self.u_max])
        detour = np.concatenate([[0.0, self.horizon_s, self.horizon_s / 2], self._rng.uniform(0, self.horizon_s, C)])
        if self._held is not None:  # the detour chosen last, what is left of it
            u, detour = np.vstack([u, self._held[0]]), np.append(detour, max(self._held[1], 0.0))
        X = self._paths(q, goal, u, detour, self.times)  # (C', T, n)
        # Why in stages: the answer is the same as asking all at once (``_survival`` is per candidate),
        # and most choices are decided by the first two (the Panda's hard runs at H = 1: 4 in 5 kept,
        # docs/control.md, the look-ahead); asking all 67 cost ~70 ms a choice there, up to 0.3 s.
        clouds = PredictedClouds(self.field.robot, seen, self._tree_of)
        if not clouds.moving:  # nothing moves: standing still is the state now, always
            phi = self._phi(X[1, :1], clouds.at(0.0))[0]
            if phi >= self.gamma:
                self.last = LookaheadChoice(True, "still", True, float(phi))
                return None
        clear, worst = yield from self._survival(X[:2], clouds)
        safe = clear == len(self.times)
        if safe[0] or safe[1]:  # the way is clear, or the obstacle does not come to the arm: the QP's own barrier
            k = 0 if safe[0] else 1
            self.last = LookaheadChoice(True, ("straight", "still")[k], True, float(worst[k]))
            return None
        rest = yield from self._survival(X[2:], clouds)
        clear, worst = np.concatenate([clear, rest[0]]), np.concatenate([worst, rest[1]])
        safe = clear == len(self.times)
        arrival = detour + np.max(
            np.abs(goal - self._turns(q, u, detour)) / self.u_max, axis=1
        )  # s to the goal along each
        # none safe: the one that meets the obstacle last (the QP's barrier has the longest to act, and the
        # next choice, 0.1 s on, looks again), the larger smallest phi among those
        if safe.any():
            i = int(np.argmin(np.where(safe, arrival, np.inf)))
        else:  # the latest contact, and among those the largest phi at it (asked now where the spheres decided it)
            worst = self._worst_at_contact(X, clear, worst, np.flatnonzero(clear == clear.max()), clouds)
            i = int(np.lexsort((-worst, -clear))[0])
        self.last = LookaheadChoice(False, "detour", bool(safe[i]), float(worst[i]))
        self.changed += 1
        return u[i], float(detour[i])

    def _tree_of(self, cloud: np.ndarray) -> cKDTree:
        """The k-d tree of ``cloud``, kept while the still cloud stays the same (a cell's map: its tree
        costs ~3 ms on the Panda's 8 257 points, the comparison ~20 us)."""
        kept = self._static_tree
        if kept is None or kept[0].shape != cloud.shape or not np.array_equal(kept[0], cloud):
            kept = self._static_tree = (cloud.copy(), cKDTree(cloud))
        return kept[1]

    def _phi(self, states: np.ndarray, points: np.ndarray) -> np.ndarray:
        """``states (B, n)`` against ``points (N, dim)`` (self term on), truncated at ``tau`` -> ``(B,)``."""
        return np.asarray(
            self.field.query(
                states.astype(np.float32), points if len(points) else None, grad=False, max_distance=self.tau
            ).distance,
            np.float64,
        )

    def _survival(self, X: np.ndarray, clouds: "PredictedClouds"):
        """``X (C, T, n)`` at ``self.times`` -> per candidate ``clear (C,)``, how many leading samples keep
        ``phi >= gamma`` (``T``: all of them), and ``worst (C,)``, its smallest ``phi`` over the samples
        asked (truncated at ``tau``; NaN where the contact was certain without the network: below).
        The samples are asked in time order, one query a sample: the candidates still clear at every
        state (self term on) against one cloud, the still clouds and the moving ones as predicted then; a
        candidate is not asked again once it meets the obstacle. (Asking every state as one batch, each
        against its own copy of the clouds, cost ~2 s a choice on the Panda: per-state clouds are beyond
        the reach filter, and candidates were asked long past their first contact.)

        A state where a point lies inside a moving sphere (deeper than ``HELD_DEPTH``) is a contact
        without asking: the field's sign is the sphere model's there (docs/query.md "Certified signs":
        ``phi <= UB < 0 < gamma``), and such states were most of a choice's network rows (the Panda's
        costliest sample: 6 410 rows for 64 states, 609 without its 17 held ones). Its value, needed only
        to rank candidates when none is safe, is left NaN for ``_worst_at_contact``.

        A state whose moving spheres have no point within ``r_s + gamma lip_s`` (``_clear``) is asked of
        the self term alone: every point's certified lower bound is then at least gamma, and so is its
        value (rule 3, docs/query.md), and the truncated answer is the self term's, the same number the
        query over the clouds gives (most samples of a choice are such states, and the query over the
        Panda's ~1e4 points pays passes over all of them for its one or two network rows). While the field has
        ``fixed_links`` (the mount's spheres checked too) there is no such shortcut."""
        C, T, _ = X.shape
        clear = np.full(C, T)
        worst = np.full(C, np.inf)
        alive = np.arange(C)
        centres = clouds.centres(X)  # (C, T, S, dim): every state's at once (states past a contact cost ~1 us each)
        for j in range(T):
            if alive.size == 0:
                break
            while self._over():
                yield  # the step's time is up: go on in the next step
            t = float(self.times[j])
            phi = np.full(alive.size, np.nan)
            held, far = clouds.near(centres[alive, j], t, None if self.field.fixed_links else self._clear)
            ask = ~held
            if (ask & far).any():  # no point within the spheres' reach of gamma: the self term alone decides
                phi[ask & far] = self._phi(X[alive[ask & far], j], clouds.none)
            if (ask & ~far).any():
                phi[ask & ~far] = self._phi(X[alive[ask & ~far], j], clouds.at(t))
            worst[alive] = np.where(ask, np.minimum(worst[alive], phi), np.nan)
            hit = ~ask | (phi < self.gamma)
            clear[alive[hit]] = j
            alive = alive[~hit]
        return clear, worst

    def _worst_at_contact(
        self, X: np.ndarray, clear: np.ndarray, worst: np.ndarray, which: np.ndarray, clouds: "PredictedClouds"
    ) -> np.ndarray:
        """``worst`` with its NaN entries among ``which`` (indices) asked: the candidate's ``phi`` at its
        contact sample ``clear[c]`` (every sample before it was ``>= gamma``, so that is its smallest)."""
        worst = worst.copy()
        todo = which[np.isnan(worst[which])]
        for j in np.unique(clear[todo]):
            c = todo[clear[todo] == j]
            worst[c] = self._phi(X[c, j], clouds.at(float(self.times[j])))
        return worst


def _clear_reach(field, gamma: float) -> np.ndarray:
    """Per moving sphere, ``r_s + gamma lip_s + CLEAR_SLACK`` (m): a point farther than that from its centre
    has a certified lower bound above gamma (``gap / lip``, docs/query.md). Not used while the field has
    ``fixed_links`` (a point in a mount sphere is a collision whatever the moving spheres' distance)."""
    robot = field.robot
    moving = np.flatnonzero(robot.sphere_body.numpy() >= 0)
    lip = kinematic_bounds(robot).lip[moving]
    return robot.sphere_radius.numpy()[moving].astype(np.float64) + gamma * lip + CLEAR_SLACK


class PredictedClouds:
    """The clouds a choice is made against, as predicted ``t`` s ahead: the still ones where they are,
    each moving one moved by its ``v t`` (``seen``: ``(cloud (N, dim), v (dim,))`` pairs). ``held`` answers
    whether a point lies inside a moving sphere of the robot, from a k-d tree per cloud (``tree_of``: a
    cloud -> its ``cKDTree``, where the caller keeps the static map's between choices)."""

    def __init__(self, robot, seen: list, tree_of=cKDTree) -> None:
        dim = seen[0][0].shape[1]
        still = [c for c, v in seen if np.linalg.norm(v) < STILL_SPEED]
        self.moving = [(c, np.asarray(v, np.float32)) for c, v in seen if np.linalg.norm(v) >= STILL_SPEED]
        self._fixed = np.concatenate([np.zeros((0, dim), np.float32), *still]).astype(np.float32)
        self._robot, self._dim, self._tree_of = robot, dim, tree_of
        self.none = np.zeros((0, dim), np.float32)  # no points: the self term alone
        # the spheres a joint moves (the mount's hold nothing: the field sets such points aside)
        moving = np.flatnonzero(robot.sphere_body.numpy() >= 0)
        self._moving_spheres = moving
        self._depth = robot.sphere_radius.numpy()[moving].astype(np.float64) - HELD_DEPTH
        self._trees: list | None = None

    def at(self, t: float) -> np.ndarray:
        """``(N, dim)`` float32: every cloud as predicted ``t`` s ahead."""
        return np.concatenate([self._fixed, *(c + np.float32(t) * v for c, v in self.moving)]).astype(np.float32)

    def centres(self, X: np.ndarray) -> np.ndarray:
        """``X (..., n)`` -> ``(..., S, dim)``: the centres of the moving spheres, from one kinematics call."""
        sph = np.asarray(self._robot.spheres(X.reshape(-1, X.shape[-1]).astype(np.float32)), np.float64)
        return sph[:, self._moving_spheres, : self._dim].reshape(*X.shape[:-1], len(self._moving_spheres), self._dim)

    def held(self, centres: np.ndarray, t: float) -> np.ndarray:
        """``centres (B, S, dim)`` (``centres``) -> ``(B,)`` bool: a point of the clouds predicted at ``t``
        lies inside one of the state's moving spheres by more than ``HELD_DEPTH``."""
        return self.near(centres, t, None)[0]

    def near(self, centres: np.ndarray, t: float, clear: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """``centres (B, S, dim)``, ``clear (S,)`` (m, or None) -> ``held (B,)`` (``held``) and ``far (B,)``:
        no point of the clouds predicted at ``t`` lies within ``clear[s]`` of sphere s's centre, for every
        moving sphere s (all False where ``clear`` is None). One k-d tree query a cloud answers both."""
        if self._trees is None:
            self._trees = [(self._tree_of(self._fixed), np.zeros(self._dim))] if len(self._fixed) else []
            self._trees += [(cKDTree(c), v.astype(np.float64)) for c, v in self.moving if len(c)]
        reach = float(self._depth.max()) if clear is None else float(max(self._depth.max(), clear.max()))
        held = np.zeros(centres.shape[:2], bool)  # (B, S)
        far = np.ones(centres.shape[:2], bool) if clear is not None else np.zeros(centres.shape[:2], bool)
        for tree, v in self._trees:  # a centre at c meets the cloud moved by v t where c - v t meets the cloud
            d, _ = tree.query(centres - t * v, distance_upper_bound=reach)
            held |= d < self._depth
            if clear is not None:
                far &= d >= clear
        return held.any(axis=1), far.all(axis=1)
