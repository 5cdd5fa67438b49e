"""The strategy library's maths: §IV-A over a strategy set that grows and shrinks at runtime.

The set starts with the bundle's candidates ρ*_1..ρ*_N and gains strategies ρ*_p synthesized
at runtime for beliefs p (``rsr_ros.runtime.library`` runs the requests).  Every strategy k
held, offline or learned, has the polytope of eqs. (6)–(7) relative to the CURRENT set:

    S_k = {p : (C_k − C_m)·p ≤ 0 for every held m,  (C_k − ℓ)·p ≤ ε}

with the bundle's ε kept (Proposition 1 over the offline candidates).  Theorem 1's proof
needs only the last row and the concavity of C* (C*(p) ≥ ℓ·p), so C_k·p − ε ≤ C*(p) holds
for every p ∈ S_k and no interval widens when the set grows; a learned strategy's S_k
contains its own p_k iff C_k·p_k − ℓ·p_k ≤ ε (Proposition 1's condition).  docs/switching.md
"The strategy library" gives the alternative (recompute ε) and why it is not taken.

Certificates: each strategy optimal at a known point q gives C*(q) = C_q·q exactly, so the
concave envelope (``rsr_ros.core.cover.ConcaveEnvelopeBound``) of every such point (the
corners (e_j, ℓ_j), the offline candidates and every synthesized ρ_p, also one later
deduplicated or evicted) bounds C* from below everywhere; min over held strategies of C_k·p
bounds it from above.  :meth:`StrategyLibrary.certificate` reports the tighter of both.

Triggers: when is ρ_p requested?  By what the domain offers: with Assumption 2 a
:class:`GapTrigger` (the certified gap at p exceeds a threshold); without it there is no
certificate, and a :class:`DistanceTrigger` requests p farther (total variation) than a
threshold from every held strategy's p (:func:`trigger_for` picks one).

Pure and deterministic: arrays in, arrays out; no I/O.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
import hashlib

import numpy as np

from rsr_ros.core.cover import ConcaveEnvelopeBound
from rsr_ros.core.game import Strategy
from rsr_ros.core.polytopes import Chooser, cost_matrix, halfspaces, MEMBERSHIP_TOL
from rsr_ros.errors import UsageError

#: Two cost rows belong to one strategy's behaviour (a duplicate is not added) when no entry
#: differs by more than this (cost units: seconds for the service robot).
ROW_TOL = 1e-6
#: A belief this close (total variation) to a point where C* is known exactly, to a held
#: strategy's p, to a failed request's or to an open request's point is not requested again.
NEAR_TV = 0.01
#: At most this many points in the concave envelope: the corners and the offline candidates
#: are always kept, the oldest learned points are dropped first (the bound stays valid, only
#: less tight).
MAX_ENVELOPE_POINTS = 256
#: Strategies held at most (offline candidates included), by default.
DEFAULT_CAP = 10
#: Default certified relative gap (upper − lower)/upper above which ρ_p is requested.
DEFAULT_GAP_THRESHOLD = 0.02
#: Default total variation from every held strategy's p above which ρ_p is requested where
#: there is no certificate (no Assumption 2).
DEFAULT_DISTANCE_TV = 0.1
#: Hex digits of a strategy id in texts (the full id is the sha256 content hash).
SHORT_ID = 8
#: Certificates kept per library version (beliefs repeat: belief_node republishes p).
CERTIFICATE_CACHE = 64


def strategy_hash(strategy: Strategy) -> str:
    """sha256 of a strategy's content: table shape, action and next-memory tables (int32 LE)
    and the initial memory; the same tables give the same id whatever their encoding."""
    h = hashlib.sha256()
    h.update(str(tuple(strategy.action.shape)).encode())
    h.update(np.ascontiguousarray(strategy.action, dtype='<i4').tobytes())
    h.update(np.ascontiguousarray(strategy.memory, dtype='<i4').tobytes())
    h.update(str(int(strategy.initial_memory)).encode())
    return h.hexdigest()


def short_id(strategy_id: str) -> str:
    """The id as texts and decision records show it."""
    return strategy_id[:SHORT_ID]


def total_variation(a, b) -> float:
    """½·Σ|a_j − b_j| of two distributions."""
    return 0.5 * float(np.abs(np.asarray(a, float) - np.asarray(b, float)).sum())


@dataclass
class Held:
    """One strategy of the set: its id, the p it is optimal at, its cost row C_k, whether it
    is an offline candidate, whether it wins from the round start (the cost row's start),
    its adoption serial (offline: its bundle index) and the decision it was last active at."""

    id: str  # noqa: A003 - the strategy's id, as bundles and records name it
    p: np.ndarray
    row: np.ndarray
    offline: bool
    starts: bool = True
    serial: int = 0
    last_active: int = 0


@dataclass(frozen=True)
class Certificate:
    """The tightest known interval lower ≤ C*(p) ≤ upper, and its parts: Theorem 1's
    (C_i·p − ε, C_i·p) where p ∈ some S_i (else None) and the concave envelope's lower bound."""

    lower: float
    upper: float
    theorem1: tuple | None
    envelope: float

    @property
    def gap(self) -> float:
        """(upper − lower)/upper, the certified relative gap (0 when upper is 0)."""
        return (self.upper - self.lower) / self.upper if self.upper > 0 else 0.0

    def as_dict(self) -> dict:
        """JSON-able (decision records)."""
        return {'lower': self.lower, 'upper': self.upper, 'gap': self.gap,
                'theorem1': None if self.theorem1 is None else list(self.theorem1),
                'envelope': self.envelope}


@dataclass(frozen=True)
class GapTrigger:
    """Request ρ_p where the certified relative gap at p exceeds ``threshold`` (Assumption 2:
    the library has ℓ and ε), unless p is near a known point (``StrategyLibrary.near``)."""

    threshold: float = DEFAULT_GAP_THRESHOLD
    kind = 'gap'

    def reason(self, lib: 'StrategyLibrary', p, extra=()) -> str | None:
        """Why ρ_p should be synthesized, or None.  p in no S_k counts only through the
        certificate (the envelope may certify p all the same); where there is none (no
        strategy held wins from the round start) every point not near a known one is."""
        if lib.near(p, extra):
            return None
        cert = lib.certificate(p)
        if cert is None:
            return 'no certificate here (the domain has no Assumption 2)'
        if cert.gap <= self.threshold:
            return None
        where = 'in no S_k' if cert.theorem1 is None else 'in an S_k'
        return f'certified gap {cert.gap:.3f} > {self.threshold:g} ({where})'


@dataclass(frozen=True)
class DistanceTrigger:
    """Request ρ_p where p is farther than ``threshold`` (total variation) from the p of every
    held strategy, every point where one was synthesized and every open or failed request: a
    domain without Assumption 2 has no certificate, only the points its strategies are for."""

    threshold: float = DEFAULT_DISTANCE_TV
    kind = 'distance'

    def distance(self, lib: 'StrategyLibrary', p, extra=()) -> float:
        """TV from p to the nearest held, synthesized or ``extra`` point."""
        known = [h.p for h in lib.held] + [q for q, _, _ in lib._points] + list(extra)
        return min(total_variation(p, q) for q in known)

    def reason(self, lib: 'StrategyLibrary', p, extra=()) -> str | None:
        """Why ρ_p should be synthesized, or None."""
        d = self.distance(lib, p, extra)
        if d <= self.threshold:
            return None
        return f'total variation {d:.3f} to the nearest known point > {self.threshold:g}'

    def covers(self, lib: 'StrategyLibrary', p) -> np.ndarray:
        """Per held strategy: p within ``threshold`` of its p (where it was made for)."""
        return np.array([total_variation(p, h.p) <= self.threshold for h in lib.held])


def trigger_for(assumption2: bool, gap_threshold: float = DEFAULT_GAP_THRESHOLD,
                distance_tv: float = DEFAULT_DISTANCE_TV):
    """The trigger a domain supports: the certified gap with Assumption 2, else the distance."""
    return GapTrigger(float(gap_threshold)) if assumption2 else DistanceTrigger(float(distance_tv))


class LibraryFull(UsageError):
    """Every held strategy is an offline candidate or the active one: none can be evicted."""


class StrategyLibrary:
    """The held strategies (cost rows, points, ids), their S_k, the envelope points and the
    certificate at p.  ``ell`` / ``epsilon`` None: a domain without Assumption 2 (no S_k, no
    certificate; the set still dedupes, caps and evicts).  ``trigger``: when ρ_p is wanted
    (default :func:`trigger_for` of whether ℓ and ε are given)."""

    def __init__(self, held: list[Held], ell=None, epsilon: float | None = None,
                 cap: int = DEFAULT_CAP, tol: float = MEMBERSHIP_TOL, trigger=None):
        if not held:
            raise UsageError('a strategy library needs at least one strategy')
        if int(cap) < len(held):
            raise UsageError(f'library cap {cap} is below the {len(held)} offline strategies')
        self.held = list(held)
        self.cap, self.tol = int(cap), float(tol)
        self.n = len(self.held[0].row)
        self.ell = None if ell is None else np.asarray(ell, dtype=float)
        self.epsilon = None if epsilon is None or self.ell is None else float(epsilon)
        self.trigger = trigger if trigger is not None else trigger_for(self.epsilon is not None)
        self.version = 0
        self._points: list[tuple[np.ndarray, float, bool]] = []     # (q, C*(q), kept)
        if self.ell is not None:
            self._points += [(e, float(v), True) for e, v in zip(np.eye(self.n), self.ell)]
            self._points += [(h.p, float(h.row @ h.p), True) for h in self.held]
        self._cache: dict = {}
        self._rebuild()

    # -- the set -----------------------------------------------------------------------------
    @property
    def C(self) -> np.ndarray:
        """The held cost rows (K×n), in index order."""
        return self._C

    @property
    def ids(self) -> list[str]:
        return [h.id for h in self.held]

    @property
    def points(self) -> np.ndarray:
        """Every point where C* is known exactly (corners first), K'×n."""
        return np.array([q for q, _, _ in self._points]) if self._points else np.empty((0, self.n))

    def _rebuild(self) -> None:
        """C, the chooser of (6)–(7) over the current set and the envelope; the certificate
        cache is dropped (runs on adoption and eviction only, never per step)."""
        self._C = np.array([h.row for h in self.held], dtype=float)
        self._starts = np.array([h.starts for h in self.held], dtype=bool)
        self.chooser = (Chooser.from_costs(self._C, self.ell, self.epsilon, self.tol)
                        if self.epsilon is not None else None)
        self._envelope = None
        if self._points and self.ell is not None:
            V = np.array([q for q, _, _ in self._points])
            y = np.array([v for _, v, _ in self._points])
            self._envelope = ConcaveEnvelopeBound(V, y)
        self._cache.clear()
        self.version += 1

    def polytopes(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """(H_k, b_k) of eqs. (6)–(7) relative to the current set (bundles, docs)."""
        if self.epsilon is None:
            raise UsageError('no polytopes: the domain has no Assumption 2 (ℓ, ε)')
        return halfspaces(self._C, self.ell, self.epsilon)

    def index(self, strategy_id: str) -> int | None:
        """The held strategy's index, None when it is not held."""
        return next((k for k, h in enumerate(self.held) if h.id == strategy_id), None)

    def duplicate(self, row) -> int | None:
        """The index of a held strategy whose cost row equals ``row`` within ROW_TOL."""
        row = np.asarray(row, dtype=float)
        close = np.flatnonzero(np.max(np.abs(self._C - row), axis=1) <= ROW_TOL)
        return int(close[0]) if close.size else None

    def near(self, p, extra=()) -> bool:
        """Whether p is within NEAR_TV of a held strategy's p, an envelope point or ``extra``."""
        p = np.asarray(p, dtype=float)
        known = [h.p for h in self.held] + [q for q, _, _ in self._points] + list(extra)
        return any(total_variation(p, q) <= NEAR_TV for q in known)

    def note(self, p, row) -> None:
        """C*(p) = row·p is known (a strategy optimal at p was synthesized): an envelope
        point, kept whether or not the strategy is added; the oldest learned point goes when
        there are more than MAX_ENVELOPE_POINTS.  Without Assumption 2 only the point counts
        (for ``near`` and the distance trigger), not the value."""
        p, row = np.asarray(p, dtype=float), np.asarray(row, dtype=float)
        value = float(row @ p) if self.ell is not None else float('nan')   # rows: not over p
        self._points.append((p, value, False))
        while len(self._points) > MAX_ENVELOPE_POINTS:
            drop = next((k for k, (_, _, kept) in enumerate(self._points) if not kept), None)
            if drop is None:
                break
            del self._points[drop]
        self._rebuild()

    def evictable(self, active: int) -> int | None:
        """The strategy to evict: the least recently active learned one (the earliest adopted
        on a tie), never the active one or an offline candidate; None if there is none."""
        learned = [k for k, h in enumerate(self.held) if not h.offline and k != active]
        if not learned:
            return None
        return min(learned, key=lambda k: (self.held[k].last_active, self.held[k].serial))

    def add(self, held: Held, active: int) -> tuple[int, list[str]]:
        """Add ``held`` (its point noted separately), evicting while over the cap.

        Returns (its index, the ids evicted, in order).  Indices of strategies after an
        evicted one shift down by one; ids are stable.  LibraryFull when nothing can go.
        """
        evicted = []
        while len(self.held) >= self.cap:
            k = self.evictable(active)
            if k is None:
                raise LibraryFull(f'library full: {len(self.held)} strategies held (cap '
                                  f'{self.cap}), none evictable (offline or active)')
            evicted.append(self.held.pop(k).id)
            active -= k < active
        self.held.append(held)
        self._rebuild()
        return len(self.held) - 1, evicted

    def touch(self, k: int, when: int) -> None:
        """Strategy k is active at decision ``when`` (the eviction order's recency)."""
        self.held[k].last_active = int(when)

    # -- certificates ------------------------------------------------------------------------
    def members(self, p) -> np.ndarray:
        """Whether p ∈ S_k, per held k (all False without Assumption 2)."""
        if self.chooser is None:
            return np.zeros(len(self.held), dtype=bool)
        return self.chooser.members(np.asarray(p, dtype=float))

    def certificate(self, p) -> Certificate | None:
        """The tightest interval known at p (cached per p until the set changes); None
        without Assumption 2 or without a strategy that wins from the round start."""
        if self.epsilon is None or not self._starts.any():
            return None
        p = np.asarray(p, dtype=float)
        key = p.tobytes()
        cert = self._cache.get(key)
        if cert is not None:
            return cert
        costs = self._C @ p
        upper = float(np.min(costs[self._starts]))
        inside = self.members(p)
        theorem1 = None
        if inside.any():                                    # Theorem 1 for p ∈ S_i
            theorem1 = (float(np.max(costs[inside])) - self.epsilon,
                        float(np.min(costs[inside])))
        envelope = self._envelope.lower(p)
        lower = envelope if theorem1 is None else max(envelope, theorem1[0])
        cert = Certificate(float(lower), upper, theorem1, float(envelope))
        if len(self._cache) >= CERTIFICATE_CACHE:
            self._cache.clear()
        self._cache[key] = cert
        return cert

    def wanted(self, p, threshold: float | None = None, extra=()) -> str | None:
        """Why ρ_p should be synthesized, or None: the library's trigger (``threshold``, if
        given, replaces its threshold), ``extra`` the points of open or failed requests."""
        trigger = self.trigger if threshold is None else replace(self.trigger,
                                                                 threshold=float(threshold))
        return trigger.reason(self, p, extra)


def offline_held(C, candidates, ids, starts=None) -> list[Held]:
    """The bundle's candidates as held strategies (index i, never evicted)."""
    C = cost_matrix(C)
    P = np.asarray(candidates, dtype=float).reshape(C.shape[0], -1)
    starts = np.ones(len(C), dtype=bool) if starts is None else np.asarray(starts, dtype=bool)
    return [Held(str(ids[i]), P[i].copy(), C[i].copy(), True, bool(starts[i]), i, 0)
            for i in range(len(C))]
