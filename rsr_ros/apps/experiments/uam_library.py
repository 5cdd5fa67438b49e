"""The UAM experiment's *library* policy (issue 17 item 6): θ/τ over the bundle's strategies
and the strategies a runtime strategy library synthesizes during the run at the estimate of p.

Domain-agnostic through the Domain protocol: the trigger is the one the domain supports
(:func:`rsr_ros.core.library.trigger_for` of ``domain.assumption2``: UAM's cost is not linear
in p, so a :class:`~rsr_ros.core.library.DistanceTrigger` and no certificate); strategies come
from the domain's own ``synthesize`` in a :class:`~rsr_ros.runtime.worker.SynthesisWorker`
process, checked there by the independent checker, with its cost row ``domain.costs``.
Vectorised over the runs like the other policies; each run has its own
:class:`~rsr_ros.core.library.StrategyLibrary`:

* **Requests**, from minute ``warmup`` on (the estimator's memory 1/(1−λ); before it p̂ is
  mostly its prior), at a legal switching point (θ's V full) with no request open: when the
  run's Dirichlet estimate p̂ is farther than ``distance_tv`` (total variation) from every
  held strategy's p, every point synthesized for the run and every failed request, ρ_q is
  requested for q, p̂ on a grid of step ``grid`` (every component at least one step), unless
  q itself is known.  The grid is what lets runs share syntheses.
* **Adoption**, deterministic: a request made after minute t is due at the run's first legal
  switching point from minute t + ``adopt_after`` on, and the experiment waits for the worker
  there.  The strategy joins the run's set (a duplicate cost row is not added; over the cap
  the least recently active learned one goes); θ's V and the active memory carry over.  One
  synthesis per distinct point serves every run (:class:`~rsr_ros.runtime.synthesis_cache.
  SynthesisCache`), so the numbers do not depend on the machine's load, except where a
  synthesis takes about the worker's time limit (:data:`TIME_LIMIT_S`): one that exceeds it
  fails for every run that asks, and those runs keep θ/τ over what they hold.
* **τ**: among the held strategies winning from g', the least C(ρ, p̂) at τ's grid point
  (exact, cached per point and strategy): the candidates everywhere, as for *switching*, and
  a learned ρ_q where p̂ is within ``distance_tv`` of q (where the trigger counts it as held).
* **θ** and the memory rule: ``core.switching.theta_many`` and
  ``core.controller.restart_on_switch``, unchanged.

Its liveness bound is ``uam_liveness.switched_bound`` over every strategy it played.
"""
from __future__ import annotations

import math
import resource
import time

import numpy as np

from rsr_ros.core.controller import restart_on_switch
from rsr_ros.core.library import (DEFAULT_CAP, DEFAULT_DISTANCE_TV, Held, LibraryFull,
                                  offline_held, strategy_hash, StrategyLibrary, trigger_for)
from rsr_ros.core.switching import Tables, theta_many
from rsr_ros.runtime.synthesis_cache import point_key, SynthesisCache
from rsr_ros.runtime.worker import OK, SynthesisWorker, WorkerSpec

#: Requests are for points of the simplex grid of this step (whatever τ's grid): synthesis
#: here takes 2–100 s and tables of up to ~200 MB where a vertiport's q is one 0.05-step, so
#: the runs must share few points (docs/uam.md "The library policy").
GRID = 0.1
#: A request made after minute t is due at the run's first legal switching point from minute
#: t + this on (one synthesis takes seconds of CPU time here: it fits in a one-minute step).
ADOPT_AFTER_MINUTES = 1
#: Without forgetting (λ = 1) the estimator's memory is unbounded: the warm-up, in minutes.
WARMUP_MAX_MINUTES = 60
#: The worker's limit per synthesis in the experiment (wall s).  The grid points the runs
#: ask for took at most 5.8 s of CPU time (2026-12-24), except three B-heavy ones (at
#: [0.1, 0.6, 0.1, 0.2] the search runs to its cap d_max: 67 s CPU, ~1 850 memory values, a
#: strategy worse at the changed p than the candidates): those time out, the runs that
#: asked keep θ/τ over what they hold and do not ask near that point again.  A point near
#: the limit could time out or not depending on the load (docs/uam.md).
TIME_LIMIT_S = 30.0


def worker_cache(domain, time_limit: float = TIME_LIMIT_S) -> SynthesisCache:
    """The experiment's synthesis source: one worker process for the domain (requests run in
    submission order, none superseded), each synthesis limited to ``time_limit`` s."""
    return SynthesisCache(SynthesisWorker(WorkerSpec(domain.name, domain.config_path,
                                                     time_limit), supersede=False))


def ended_children_cpu() -> float:
    """CPU seconds of this process's ended children: the worker processes once closed or
    killed (a timed-out synthesis's CPU time, which its outcome cannot report, included)."""
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def warmup_minutes(forgetting: float) -> int:
    """The estimator's memory ⌈1/(1−λ)⌉ (minutes), at most WARMUP_MAX_MINUTES."""
    if forgetting >= 1:
        return WARMUP_MAX_MINUTES
    return min(WARMUP_MAX_MINUTES, math.ceil(round(1 / (1 - forgetting), 6)))


def grid_point(p, k: int) -> np.ndarray:
    """The point a request is for: p on the simplex grid of step 1/k, every component at
    least 1/k (largest remainders first)."""
    x = np.asarray(p, dtype=float) * k
    c = np.maximum(np.floor(x).astype(np.int64), 1)
    while c.sum() < k:
        c[int(np.argmax(x - c))] += 1
    while c.sum() > k:
        c[int(np.argmax(np.where(c > 1, c - x, -np.inf)))] -= 1
    return c / k


class LibraryPolicy:
    """θ/τ over the candidates and the strategies each run's library adopts (see the module).

    ``strategies``/``winning``/``rows``: the bundle's candidates, their W and cost rows;
    ``costs``: τ's :class:`~rsr_ros.apps.experiments.uam.CostTable` (shared with switching);
    ``estimator``: a fresh estimator over the runs; ``cache``: the synthesis cache.
    """

    def __init__(self, domain, bundle, strategies, winning, costs, estimator, cache,
                 warmup: int, distance_tv: float = DEFAULT_DISTANCE_TV, grid: float = GRID,
                 cap: int = DEFAULT_CAP, adopt_after: int = ADOPT_AFTER_MINUTES):
        runs = len(estimator.alpha)
        self.domain, self.costs, self.est, self.cache = domain, costs, estimator, cache
        self.warmup, self.adopt_after, self.distance_tv = int(warmup), int(adopt_after), \
            float(distance_tv)
        self.grid_k = int(round(1 / grid))
        self.trigger = trigger_for(domain.assumption2, distance_tv=distance_tv)
        ell = bundle.ell if domain.assumption2 else None
        eps = float(bundle['epsilon']) if domain.assumption2 else None
        self.strategies, self.winning = list(strategies), list(winning)
        self.ids = [strategy_hash(s) for s in self.strategies]
        self.rows = [np.asarray(r, dtype=float) for r in bundle.C]
        self.n_offline = len(self.strategies)
        self.tables = Tables(self.winning, domain.spec.guarantees)
        self.initial = np.array([s.initial_memory for s in self.strategies], dtype=np.int64)
        self.libs = [StrategyLibrary(offline_held(bundle.C, bundle.P, self.ids), ell, eps, cap,
                                     trigger=self.trigger) for _ in range(runs)]
        self.glob = [list(range(self.n_offline)) for _ in range(runs)]   # local → global
        self.open: list = [None] * runs             # (belief point, due minute) per run
        self.failed: list = [[] for _ in range(runs)]
        self.by_point: dict = {}                    # point key → global index or None
        self.learned_costs: dict = {}               # (τ key, global index) → C(ρ, q)
        self.fingerprint = domain.fingerprint()
        g0 = int(np.flatnonzero(domain.game.init)[0])
        first = costs.choose(self.est.mean()[0], self.tables.winners[g0])   # τ(ε, p̂_0)
        self.active = np.full(runs, first, dtype=np.int64)
        self.memory = self.initial[self.active]
        self.V = np.full(runs, self.tables.full, dtype=np.int64)
        self._next_memory = self.memory
        self.estimates, self.switch_times, self.adoptions = [], [], []
        self.requests = self.duplicates = self.full = 0
        self.added = np.zeros(runs, dtype=np.int64)
        self.size_max = self.n_offline
        self.failures: dict = {}
        self.waited_seconds = 0.0

    # -- playing -------------------------------------------------------------------------------
    def action(self, t, g, e):
        """ρ_i(m, g, e) per run, looked up in each active strategy's own tables."""
        a = np.empty(len(g), dtype=np.int64)
        m2 = np.empty(len(g), dtype=np.int64)
        for k in np.unique(self.active):
            sel = self.active == k
            st = self.strategies[k]
            m, gg, ee = self.memory[sel], g[sel], e[sel]
            a[sel] = st.action[m, gg, ee]
            m2[sel] = np.clip(st.memory[m, gg, ee], 0, st.num_memory - 1)
        self._next_memory = m2
        return a

    def after(self, t, g, e, a, g2, e_raw):
        """The estimate, the checkpoint (adopt what is due), τ, θ, then new requests."""
        p_hat = self.est.update(e_raw)
        self.estimates.append(p_hat.mean(axis=0))
        legal = self.V == self.tables.full
        for r in np.flatnonzero(legal):
            if self.open[r] is not None and self.open[r][1] <= t:
                self._adopt(int(r), t)
        region = np.full(len(g2), -1, dtype=np.int64)
        for r in np.flatnonzero(legal):         # θ reads the region only where V is full
            region[r] = self.choose(int(r), p_hat[r], int(g2[r]))
        V, i = theta_many(self.tables, self.V, self.active, g, g2, region)
        m = restart_on_switch(self.active, i, self._next_memory, self.initial)
        for r in np.flatnonzero(i != self.active):
            self.switch_times.append((int(r), t + 1, int(self.active[r]), int(i[r])))
            self._touch(int(r), int(self.active[r]), t)
        self.V, self.active, self.memory = V, i, m
        if t + 1 < self.warmup:
            return
        for r in np.flatnonzero(V == self.tables.full):
            lib = self.libs[r]
            if self.open[r] is None and lib.wanted(p_hat[r], None, self.failed[r]):
                q = grid_point(p_hat[r], self.grid_k)
                if not lib.near(q, self.failed[r]):
                    self.open[r] = (q, t + self.adopt_after)
                    self.cache.request(q)
                    self.requests += 1

    def choose(self, r: int, p_hat, g2: int) -> int:
        """τ for run r: the held strategy of least C(ρ, p̂) among those it may play at g'."""
        lib, glob = self.libs[r], self.glob[r]
        key = self.costs.key(p_hat)
        covers = getattr(self.trigger, 'covers', None)
        near = covers(lib, p_hat) if covers else None
        best, best_cost = -1, math.inf
        offline = self.costs.costs(p_hat)
        for j, k in enumerate(glob):
            far = near is not None and not lib.held[j].offline and not near[j]
            if far or not self.tables.winners[g2, k]:
                continue
            c = offline[k] if k < self.n_offline else self._cost(key, k)
            if c < best_cost:
                best, best_cost = k, c
        return best

    def _cost(self, key, k: int) -> float:
        if (key, k) not in self.learned_costs:
            q = np.array([*key, self.costs.k - sum(key)], dtype=float) / self.costs.k
            self.learned_costs[key, k] = self.domain.evaluate(self.strategies[k], q)
        return self.learned_costs[key, k]

    def _touch(self, r: int, k: int, t: int) -> None:
        """Run r's strategy k (global) was active until minute t (the eviction order)."""
        glob = self.glob[r]
        if k in glob:
            self.libs[r].touch(glob.index(k), t)

    # -- the library ---------------------------------------------------------------------------
    def _adopt(self, r: int, t: int) -> None:
        """Run r's open request is due at minute t: add its strategy to r's set."""
        q, _due = self.open[r]
        self.open[r] = None
        k = self._resolve(q)
        lib = self.libs[r]
        if k is None:
            self.failed[r].append(q)
            return
        lib.note(q, self.rows[k])
        if lib.duplicate(self.rows[k]) is not None:
            self.duplicates += 1
            return
        before = lib.ids
        held = Held(self.ids[k], q.copy(), self.rows[k].copy(), False, True,
                    serial=int(self.added[r]) + self.n_offline, last_active=t)
        try:
            lib.add(held, self.glob[r].index(int(self.active[r])))
        except LibraryFull:
            self.full += 1
            return
        keep = [before.index(x) for x in lib.ids[:-1]]
        self.glob[r] = [self.glob[r][j] for j in keep] + [k]
        self.added[r] += 1
        self.size_max = max(self.size_max, len(lib.held))
        self.adoptions.append((r, t + 1, k, [float(v) for v in q]))

    def _resolve(self, q) -> int | None:
        """The global index of the strategy synthesized at q (waiting for it), None if the
        synthesis failed; a strategy returned for two points is held once."""
        key = point_key(q)
        if key not in self.by_point:
            t0 = time.perf_counter()
            o = self.cache.outcome(q)
            self.waited_seconds += time.perf_counter() - t0
            k = None
            if o.status != OK or o.message.get('fingerprint') != self.fingerprint:
                status = o.status if o.status != OK else 'fingerprint'
                self.failures[status] = self.failures.get(status, 0) + 1
            elif o.message['id'] in self.ids:
                k = self.ids.index(o.message['id'])
            else:
                k = len(self.strategies)
                self.strategies.append(o.strategy)
                self.winning.append(np.asarray(o.winning, dtype=bool))
                self.ids.append(o.message['id'])
                self.rows.append(np.asarray(o.message['costs'], dtype=float))
                self.initial = np.append(self.initial, o.strategy.initial_memory)
                self.tables = Tables(self.winning, self.domain.spec.guarantees,
                                     reuse=self.tables)
            self.by_point[key] = k
        return self.by_point[key]

    def stats(self) -> dict:
        """The summary's ``library`` entry (the cache's synthesis totals added by the caller)."""
        return {'trigger': self.trigger.kind, 'distance_tv': self.distance_tv,
                'grid': 1 / self.grid_k, 'warmup_minutes': self.warmup,
                'adopt_after_minutes': self.adopt_after, 'cap': self.libs[0].cap,
                'requests': self.requests, 'strategies_added': int(self.added.sum()),
                'strategies_added_per_run_mean': round(float(self.added.mean()), 2),
                'strategies_added_per_run_max': int(self.added.max()),
                'library_size_max': int(self.size_max), 'duplicates': self.duplicates,
                'full': self.full, 'failed_requests': dict(self.failures),
                'distinct_strategies_learned': len(self.strategies) - self.n_offline,
                'learned_cost_evaluations': len(self.learned_costs),
                'waited_for_worker_seconds': round(self.waited_seconds, 2),
                'adoptions_run1': [[t, k + 1, q] for r, t, k, q in self.adoptions if r == 0]}


def summary(domain, policy: LibraryPolicy, cache, phases: dict, changed) -> dict:
    """The summary's ``library`` entry: the policy's counts, adoptions per phase, the worker's
    synthesis totals (one synthesis per distinct point, checks and cost rows included) and
    what the learned strategies cost at the changed p (exact)."""
    out = policy.stats()
    out['adopted_by_phase'] = {ph: sum(lo <= t < hi for _r, t, _k, _q in policy.adoptions)
                               for ph, (lo, hi) in phases.items()}
    syn = cache.stats()
    out['time_limit_seconds'] = getattr(getattr(cache.source, 'spec', None), 'time_limit', None)
    out.update({'synthesized_points': syn['points'], 'synthesized_strategies': syn['strategies'],
                'synthesis_failures': syn['failures'], 'failed_points': syn['failed_points'],
                'synthesis_cpu_seconds': syn['cpu_seconds'],
                'synthesis_cpu_seconds_max': syn['cpu_seconds_max'],
                'synthesis_wall_seconds': syn['wall_seconds']})
    learned = policy.strategies[policy.n_offline:]
    at = sorted(domain.evaluate(st, changed) for st in learned)
    out['learned_cost_at_changed_p'] = {'min': round(at[0], 4) if at else None,
                                        'median': round(float(np.median(at)), 4) if at else None}
    return out
