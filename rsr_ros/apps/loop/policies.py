"""The comparison's policies: what plays each round of the in-process closed loop.

All play from the same game-state tracking (``rsr_ros.runtime.mission.MissionRuntime``):

* ``switching`` — the bundle's strategies under θ/τ (§IV-B), the belief from the filter;
* ``fixed`` — one uninformed strategy for the whole run: ``gr1.synthesize(game, spec)``, the
  GR(1) strategy the solver extracts without any cost (it ignores p);
* ``resynth`` — exact re-synthesis ``domain.synthesize(p)`` for the belief p at every round
  start (§III's C*(p); the round start is in every winning region);
* ``library`` — switching plus the runtime strategy library (``rsr_ros.runtime.library``,
  :data:`LIBRARY`: deterministic mode, so each requested ρ_p is adopted at the first legal
  switching point after its request whatever the load); the engine forecasts the beliefs
  the next round can start from (``BeliefFilter.forecast``) so that they are synthesized
  while the round runs;
* ``oracle`` — exact re-synthesis at the round's *true* p (the simulator's schedule), which
  only the simulator knows: the best any belief could do, the yardstick of the ratios.

``switching`` and ``library`` are fed the belief and let θ/τ choose; the others are fed none
(θ keeps the active strategy, the runtime's "no belief" rule) and restart their own strategy
at every round start (:class:`RoundStrategies`).
"""
from __future__ import annotations

import time

import numpy as np

from rsr_ros.core import gr1
from rsr_ros.errors import UsageError
from rsr_ros.runtime.library import DETERMINISTIC, LibrarySettings

#: Policies of the comparison, in table order.
POLICIES = ('switching', 'fixed', 'resynth', 'library', 'oracle')
#: Policies fed the belief filter's p (θ/τ picks their strategy); the rest restart a strategy
#: of their own at each round start.
BELIEF_FED = ('switching', 'library')
#: The policies that run the runtime strategy library, and its settings: deterministic (the
#: comparison must not depend on load), ρ_p requested where the certified gap exceeds 2 %
#: (issue 17's target for the expected gap), at most 10 strategies held (offline included).
LIBRARY_POLICIES = ('library',)
LIBRARY = LibrarySettings(mode=DETERMINISTIC, gap_threshold=0.02, cap=10)
#: Labels of the comparison table.
LABELS = {'switching': '(a) switching θ/τ', 'fixed': '(b) fixed uninformed (GR(1))',
          'resynth': '(c) exact re-synthesis per round',
          'library': '(d) switching + runtime library',
          'oracle': '(e) oracle: re-synthesis at true p'}
#: Decimal places of p in the synthesis cache key (beliefs equal to this are one synthesis).
P_KEY_DIGITS = 12


def check(policy: str) -> str:
    """``policy`` if it is one of POLICIES, else a UsageError naming it."""
    if policy not in POLICIES:
        raise UsageError(f'policy {policy!r} is not one of {", ".join(POLICIES)}')
    return policy


def p_key(p) -> tuple:
    """A hashable key of a distribution (rounded to P_KEY_DIGITS)."""
    return tuple(round(float(v), P_KEY_DIGITS) for v in p)


class RoundStrategies:
    """The strategy a non-belief-fed policy plays in round k, given the belief at its start.

    ``fixed``: one ``gr1.synthesize`` for the run; ``resynth``: ``domain.synthesize`` at the
    belief; ``oracle``: at ``true_p(k)``.  Syntheses are cached by p and their CPU seconds
    summed in ``cpu_seconds``.
    """

    def __init__(self, policy: str, domain, true_p=None):
        if check(policy) in BELIEF_FED:
            raise UsageError(f'policy {policy!r} is belief-fed: θ/τ chooses its strategies')
        if policy == 'oracle' and true_p is None:
            raise UsageError('the oracle policy needs the true p of each round (true_p)')
        self.policy, self.domain, self.true_p = policy, domain, true_p
        self.cpu_seconds = 0.0
        self.syntheses = 0
        #: C*(p) by the exact p resynth synthesized at (tuple of floats): what a report of
        #: the same beliefs can reuse float for float (``report.optima``'s ``known``)
        self.exact: dict = {}
        self._cache: dict = {}

    def __call__(self, round_index: int, belief) -> object:
        """The strategy to play in round ``round_index`` (``belief``: p at its start)."""
        if self.policy == 'fixed':
            return self._cached('fixed', self._uninformed)
        p = (np.asarray(self.true_p(round_index), float) if self.policy == 'oracle'
             else np.asarray(belief, float))
        return self._cached(p_key(p), lambda: self._at(p))

    @property
    def optima(self) -> dict:
        """p_key -> C*(p) of each belief resynth synthesized at (its strategy's value)."""
        return {p_key(p): v for p, v in self.exact.items()}

    def _at(self, p):
        strategy = self.domain.synthesize(p)
        if self.policy == 'resynth':        # synthesized at the belief: its value is C*(p_t)
            self.exact[tuple(float(v) for v in p)] = float(strategy.meta['value'])
        return strategy

    def _uninformed(self):
        return gr1.synthesize(self.domain.game, self.domain.spec)

    def _cached(self, key, make):
        if key not in self._cache:
            t0 = time.process_time()
            self._cache[key] = make()
            self.cpu_seconds += time.process_time() - t0
            self.syntheses += 1
        return self._cache[key]


def expected_gap(expected, optima) -> float:
    """Mean over rounds of (C(ρ_played, p_t) − C*(p_t)) / C*(p_t): how much more the strategy
    played expects than the best one at the belief p_t of the round's start (noise-free)."""
    e, o = np.asarray(expected, float), np.asarray(optima, float)
    if e.shape != o.shape:
        raise UsageError(f'expected has {e.size} rounds, optima {o.size}: one each')
    return float(np.mean((e - o) / o)) if e.size else float('nan')


def add_gaps(results: dict, domain, optima: dict | None = None) -> dict:
    """Add to each policy's summary (``LoopResult.summary()``, by policy) ``optima`` (C*(p_t)
    per round), ``expected_gap`` and ``ratio_to_oracle`` (its mean time to find over the
    oracle's, when the oracle ran).  C*(p_t) is computed once per distinct p_t (the
    beliefs are common to all policies: the humans and the finds are) from ``optima``
    {p_key: C*} and the ``optima`` the summaries bring (resynth's), ``domain.optimum``
    for the rest.  Returns the C* cache."""
    cache = dict(optima or {})
    for s in results.values():
        cache.update({tuple(k): v for k, v in s.get('known_optima', [])})
    for s in results.values():
        row = []
        for p in s['round_beliefs']:
            key = p_key(p)
            if key not in cache:
                cache[key] = float(domain.optimum(np.asarray(p, float)))
            row.append(cache[key])
        s['optima'] = row
        s['expected_gap'] = expected_gap(s['expected'], row)
    oracle = results.get('oracle', {}).get('mean_time_to_find')
    for s in results.values():
        s['ratio_to_oracle'] = (s['mean_time_to_find'] / oracle) if oracle else None
    return cache
