"""Discrete Bayes filter over the candidate rooms: the runtime information p (paper §V-A).

Two quantities are kept.  The *round posterior* is where the human is now: within a round
the human does not move (DESIGN.md), so it changes by measurement updates only
(filterpy's ``discrete_bayes.update``).  The *habit* h is where the human tends to be:
forgetting Dirichlet-like counts over the rooms the human was found in, plus a pseudo-count
so no room ever has probability 0.  h is the prior of the next round and is what is
published as the paper's p (line 112: "the probability distribution over the human's
possible locations", used to choose the visiting order at round start).  See docs/belief.md.

Pure Python + numpy: no rclpy.  The wire formats (observation strings, the labelled
``Float64MultiArray`` layout) are in :mod:`rsr_ros.runtime.wire`.
"""
from __future__ import annotations

import math

import numpy as np

from rsr_ros.errors import ConfigError
from rsr_ros.runtime.wire import format_observation, room_labels, WireError

#: Default sensor model: P(seen | human in the room looked into).
P_DETECT = 0.95
#: Default sensor model: P(seen | human not in the room looked into).
P_FALSE_ALARM = 0.02
#: Default forgetting factor λ of the habit counts (see docs/belief.md for the trade-off).
FORGETTING = 0.9
#: Default pseudo-count α added to every room's habit count.
PSEUDO_COUNT = 0.1
#: Default candidate rooms of the service-robot domain (config/service_robot.yaml).
ROOMS = ('R1', 'R4', 'R8')

#: Total-variation distance below which the published p counts as having tracked the truth.
TRACKING_TOLERANCE = 0.1
#: A simulated round that has not found the human after this many looks is an error.
MAX_LOOKS_PER_ROUND = 1000


class BeliefError(WireError):
    """An observation the filter cannot take (an unknown room, an impossible look)."""


class InconsistentObservation(BeliefError):
    """The observation has zero probability under the model and the current posterior."""


def _number(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(f'{name} must be a finite number, got {value!r}')
    return float(value)


def validate_sensor_model(p_detect: float, p_false_alarm: float) -> None:
    """Require 0 ≤ p_false_alarm < p_detect ≤ 1 (seeing must be evidence for presence)."""
    pd, pfa = _number('p_detect', p_detect), _number('p_false_alarm', p_false_alarm)
    if not 0.0 < pd <= 1.0:
        raise ConfigError(f'p_detect must be in (0, 1], got {p_detect!r}')
    if not 0.0 <= pfa < 1.0:
        raise ConfigError(f'p_false_alarm must be in [0, 1), got {p_false_alarm!r}')
    if not pfa < pd:
        raise ConfigError(
            f'p_false_alarm ({p_false_alarm!r}) must be smaller than p_detect ({p_detect!r})')


def validate_habit_model(forgetting: float, pseudo_count: float) -> None:
    """Require λ ∈ (0, 1] and α > 0 (α > 0 keeps every room's probability positive)."""
    lam, alpha = _number('forgetting', forgetting), _number('pseudo_count', pseudo_count)
    if not 0.0 < lam <= 1.0:
        raise ConfigError(f'forgetting must be in (0, 1], got {forgetting!r}')
    if not alpha > 0.0:
        raise ConfigError(f'pseudo_count must be > 0, got {pseudo_count!r}')


def total_variation(a, b) -> float:
    """Total-variation distance ½·Σ|a_j − b_j| of two distributions over the same rooms."""
    return 0.5 * float(np.abs(np.asarray(a, float) - np.asarray(b, float)).sum())


class BeliefFilter:
    """Bayes filter over ``labels``: round posterior (observe) and habit prior p (end_round)."""

    def __init__(self, labels=ROOMS, p_detect: float = P_DETECT,
                 p_false_alarm: float = P_FALSE_ALARM, forgetting: float = FORGETTING,
                 pseudo_count: float = PSEUDO_COUNT, initial=None):
        """``initial``: per-room habit counts, as if found there that often; None = none."""
        self._labels = room_labels(labels)
        self._index = {label: i for i, label in enumerate(self._labels)}
        n = len(self._labels)
        if initial is None:
            initial = np.zeros(n)
        initial = np.array(initial, dtype=float)
        if initial.shape != (n,) or not np.all(np.isfinite(initial)) or np.any(initial < 0):
            raise ConfigError(f'initial must be {n} non-negative counts, got {initial.tolist()}')
        self._initial = initial
        self.set_sensor_model(p_detect, p_false_alarm)
        self.set_habit_model(forgetting, pseudo_count)
        self.reset()

    # -- configuration ------------------------------------------------------------------
    def set_sensor_model(self, p_detect: float, p_false_alarm: float) -> None:
        """Change P(seen | here) and P(seen | elsewhere); the current state is kept."""
        validate_sensor_model(p_detect, p_false_alarm)
        self.p_detect, self.p_false_alarm = float(p_detect), float(p_false_alarm)
        n = len(self._labels)
        # Likelihood vectors L(z | human in room j), one per (room looked into, outcome).
        table = {}
        for i, label in enumerate(self._labels):
            seen = np.full(n, self.p_false_alarm)
            seen[i] = self.p_detect
            not_seen = 1.0 - seen
            for vec in (seen, not_seen):
                vec.flags.writeable = False
            table[label, True], table[label, False] = seen, not_seen
        self._likelihoods = table

    def set_habit_model(self, forgetting: float, pseudo_count: float) -> None:
        """Change λ and α; the counts are kept, p is recomputed (the posterior is not)."""
        validate_habit_model(forgetting, pseudo_count)
        self.forgetting, self.pseudo_count = float(forgetting), float(pseudo_count)
        if hasattr(self, '_counts'):
            self._p = self._habit()

    # -- state ----------------------------------------------------------------------------
    @property
    def labels(self) -> tuple[str, ...]:
        """The rooms, in the order of every vector this filter returns."""
        return self._labels

    @property
    def p(self) -> np.ndarray:
        """The habit h: prior of the next round, the runtime information p that is published."""
        return self._p.copy()

    @property
    def posterior(self) -> np.ndarray:
        """Where the human is now, given this round's observations."""
        return self._posterior.copy()

    @property
    def counts(self) -> np.ndarray:
        """Forgetting counts of past rounds' finds (without the pseudo-count)."""
        return self._counts.copy()

    def index(self, room: str) -> int:
        """Position of ``room`` in ``labels``; BeliefError naming it if unknown."""
        try:
            return self._index[room]
        except (KeyError, TypeError):
            raise BeliefError(
                f'unknown room {room!r} (rooms are {", ".join(self._labels)})') from None

    def likelihood(self, room: str, seen: bool) -> np.ndarray:
        """L_j = P(observation | human in room j) for looking into ``room``."""
        self.index(room)
        return self._likelihoods[room, bool(seen)].copy()

    def reset(self) -> None:
        """Forget everything: counts back to ``initial``, a fresh round starting from p."""
        self._counts = self._initial.copy()
        self._p = self._habit()
        self._posterior = self._p.copy()
        self.rounds = 0
        self.looks = 0

    def _habit(self) -> np.ndarray:
        # h_j = (c_j + α) / Σ_k (c_k + α): the Dirichlet(c + α) mean.
        h = self._counts + self.pseudo_count
        return h / h.sum()

    # -- updates --------------------------------------------------------------------------
    def observe(self, room: str, seen: bool) -> np.ndarray:
        """Measurement update for looking into ``room``; returns the new round posterior."""
        if room not in self._index:
            self.index(room)
        likelihood = self._likelihoods[room, bool(seen)]
        prior = self._posterior
        if float(np.dot(likelihood, prior)) <= 0.0:
            raise InconsistentObservation(
                f'{format_observation(room, seen)} is impossible under the current posterior '
                f'(p_detect={self.p_detect}, p_false_alarm={self.p_false_alarm})')
        # imported here: filterpy's package imports scipy.stats (~0.4 s of CPU), which a
        # node process that never updates (switcher_node, a failed start) need not pay
        from filterpy.discrete_bayes import update as bayes_update
        self._posterior = bayes_update(likelihood, prior)
        self.looks += 1
        return self._posterior.copy()

    def end_round(self, found_room: str) -> np.ndarray:
        """The human was found in ``found_room``: update the habit; next round starts from p.

        Motion model between rounds: the human relocates to a room drawn from the habit,
        c ← λ·c + onehot(found_room), p = (c + α) / Σ(c + α).  Returns the new p.
        """
        i = self.index(found_room)
        self._counts *= self.forgetting
        self._counts[i] += 1.0
        self._p = self._habit()
        self._posterior = self._p.copy()
        self.rounds += 1
        self.looks = 0
        return self._p.copy()

    def forecast(self) -> np.ndarray:
        """The p each room's find would give (row j: ``end_round(labels[j])``), state kept.

        The habit update depends only on the room the human is found in, so the belief at
        the next round start is one of these c points, known while the round runs (the
        strategy library prefetches them).
        """
        rows = self._counts * self.forgetting + np.eye(len(self._labels))
        h = rows + self.pseudo_count
        return h / h.sum(axis=1, keepdims=True)

    def min_probability(self) -> float:
        """A lower bound on every entry of p from now on (positive: the pseudo-count's job).

        Total count T obeys T ← λ·T + 1, so T ≤ max(T_now, 1/(1−λ)) for λ < 1; for λ = 1 it
        grows by one per round and the bound below holds for the current state only.
        """
        n = len(self._labels)
        total = float(self._counts.sum())
        if self.forgetting < 1.0:
            total = max(total, 1.0 / (1.0 - self.forgetting))
        return self.pseudo_count / (total + n * self.pseudo_count)


# -- tracking experiment --------------------------------------------------------------------
def _simulate_round(filt: BeliefFilter, truth: np.ndarray, rng) -> int:
    """One round: the human is drawn from ``truth``; the robot looks into the most likely
    room until it sees someone (a false alarm also ends the round, as on the robot)."""
    human = int(rng.choice(len(truth), p=truth))
    for _ in range(MAX_LOOKS_PER_ROUND):
        look = int(np.argmax(filt._posterior))
        p_seen = filt.p_detect if look == human else filt.p_false_alarm
        seen = bool(rng.random() < p_seen)
        filt.observe(filt.labels[look], seen)
        if seen:
            filt.end_round(filt.labels[look])
            return filt.looks
    raise RuntimeError(f'round not finished after {MAX_LOOKS_PER_ROUND} looks')


def tracking_experiment(before=(0.7, 0.1, 0.2), after=(0.2, 0.1, 0.7), change_round: int = 60,
                        rounds_after: int = 80, seeds=range(200), labels=ROOMS,
                        p_detect: float = P_DETECT, p_false_alarm: float = P_FALSE_ALARM,
                        forgetting: float = FORGETTING, pseudo_count: float = PSEUDO_COUNT,
                        tolerance: float = TRACKING_TOLERANCE) -> dict:
    """Rounds after a change of the human's true distribution until TV(p, after) < tolerance.

    Per seed: ``change_round`` rounds with the human drawn from ``before``, then
    ``rounds_after`` from ``after``; each round is a simulated greedy search with the sensor
    model.  Also reports the steady-state TV (noise) over the last half of both phases.
    """
    before, after = np.asarray(before, float), np.asarray(after, float)
    hits, steady_before, steady_after = [], [], []
    for seed in seeds:
        rng = np.random.default_rng(seed)
        filt = BeliefFilter(labels, p_detect, p_false_alarm, forgetting, pseudo_count)
        for k in range(change_round):
            _simulate_round(filt, before, rng)
            if k >= change_round // 2:
                steady_before.append(total_variation(filt._p, before))
        hit = None
        for k in range(1, rounds_after + 1):
            _simulate_round(filt, after, rng)
            tv = total_variation(filt._p, after)
            if hit is None and tv < tolerance:
                hit = k
            if k > rounds_after // 2:
                steady_after.append(tv)
        hits.append(hit)
    reached = [h for h in hits if h is not None]
    # Seeds that never reached count as +inf for the quantiles.
    padded = np.array([h if h is not None else np.inf for h in hits], dtype=float)

    def quantile(values, q):
        v = float(np.quantile(values, q, method='inverted_cdf')) if len(values) else math.nan
        return v if math.isfinite(v) else None

    return {
        'parameters': {'before': before.tolist(), 'after': after.tolist(),
                       'change_round': change_round, 'rounds_after': rounds_after,
                       'seeds': len(hits), 'p_detect': p_detect,
                       'p_false_alarm': p_false_alarm, 'forgetting': forgetting,
                       'pseudo_count': pseudo_count, 'tolerance': tolerance},
        'rounds_to_track': {'median': quantile(padded, 0.5), 'q90': quantile(padded, 0.9),
                            'max': quantile(padded, 1.0),
                            'not_reached': len(hits) - len(reached)},
        'steady_tv_before': {'mean': float(np.mean(steady_before)),
                             'q90': quantile(steady_before, 0.9)},
        'steady_tv_after': {'mean': float(np.mean(steady_after)),
                            'q90': quantile(steady_after, 0.9)},
        'per_seed': hits,
    }
