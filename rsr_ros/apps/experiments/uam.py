"""The UAM experiment of paper §V-B (Fig. 4): runtime estimator, τ/θ, simulation.

Four policies run on the same sampled request streams (common random numbers), each
vectorised over the runs: *switching* (Dirichlet estimate with forgetting → τ picks the
candidate strategy of least evaluated cost → θ of ``rsr_ros.core.switching`` lets it switch
only after all three goals were met), *library* (switching over the candidates and the
strategies a runtime library synthesizes at the estimate during the run, in a worker
process: ``rsr_ros.apps.experiments.uam_library``), *re-synthesis* (the search re-run at the
true p at every change) and *uninformed* (the p-independent GR(1) strategy).  The cost is
not linear in p (no Assumption 2): no Theorem-1 bounds here.  Figure: ``apps.plots.uam``.
"""
from __future__ import annotations

import json
import time

import numpy as np

from rsr_ros.apps.experiments import uam_library
from rsr_ros.apps.experiments.uam_liveness import library_bound, loop_bounds
from rsr_ros.apps.plots.uam import plot
from rsr_ros.bundle import format as bundles
from rsr_ros.core.controller import SwitchedController
from rsr_ros.core.game import NO_ACTION, Strategy
from rsr_ros.core.switching import Tables
from rsr_ros.domains.config import need, need_in
from rsr_ros.domains.synthesis import is_stale
from rsr_ros.domains.uam.bundle import verified
from rsr_ros.domains.uam.game import HOLD, NONE, probability, VERTIPORTS
from rsr_ros.errors import ConfigError, VerificationError
from rsr_ros.runtime.synthesis_cache import SynthesisCache

POLICIES = ('switching', 'library', 're-synthesis', 'uninformed')
#: Estimates closer than this to the simplex boundary are clipped into it before rounding.
GRID_EPS = 1e-12
#: Vertiports: inputs and outputs 0..N_PORTS-1 name one; input NONE, output HOLD follow.
N_PORTS = len(VERTIPORTS)


# -- offline: the bundle ----------------------------------------------------------------------
def load_strategies(domain, path: str | None = None, progress=None):
    """(bundle, candidate strategies, uninformed): the committed bundle, rebuilt if stale."""
    path = path or bundles.default_path('uam')
    reason = is_stale(domain, path)
    if reason is not None:
        if progress:
            progress(f'{path}: {reason}; synthesizing')
        bundles.save(path, domain.build_bundle(progress=progress))
    b = bundles.load(path)
    strategies = [b.strategy(i) for i in range(len(b['strategies']))]
    u = b['uninformed']
    uni = Strategy(bundles.decode_table(u['action'], 'uninformed.action'),
                   bundles.decode_table(u['next_memory'], 'uninformed.next_memory'),
                   int(u['initial_memory']))
    return b, strategies, uni


# -- runtime: estimator and τ ----------------------------------------------------------------
class DirichletEstimator:
    """Bayesian update with forgetting over {A, B, C, none}, vectorised over runs.

    α_t = λ α_{t-1} + (1-λ) α_0 + 1[e_t]; the estimate is the posterior mean α_t / Σα_t.
    Forgetting (λ < 1) tracks a drifting p; the effective memory is about 1/(1-λ) minutes.
    """

    def __init__(self, prior, forgetting: float, runs: int = 1):
        self.prior = np.asarray(prior, dtype=float)
        self.lam = float(forgetting)
        self.alpha = np.tile(self.prior, (runs, 1))

    def update(self, e) -> np.ndarray:
        e = np.asarray(e, dtype=np.int64)
        self.alpha = self.lam * self.alpha + (1 - self.lam) * self.prior
        self.alpha[np.arange(len(self.alpha)), e] += 1.0
        return self.mean()

    def mean(self) -> np.ndarray:
        return self.alpha / self.alpha.sum(axis=1, keepdims=True)


class CostTable:
    """C(ρ_i, p̂) for τ, exact by the Markov chain at p̂ rounded to a simplex grid, cached."""

    def __init__(self, domain, strategies, step: float):
        self.domain, self.strategies = domain, strategies
        self.k = int(round(1 / step))
        self.cache: dict[tuple, np.ndarray] = {}

    def key(self, p) -> tuple:
        q = np.clip(np.asarray(p, dtype=float), GRID_EPS, None)
        c = np.rint(q[:N_PORTS] / q.sum() * self.k).astype(int)
        while c.sum() > self.k:                          # keep q_none = 1 - Σ ≥ 0
            c[int(np.argmax(c))] -= 1
        return tuple(int(x) for x in c)

    def costs(self, p) -> np.ndarray:
        key = self.key(p)
        if key not in self.cache:
            q = np.array([*key, self.k - sum(key)], dtype=float) / self.k
            self.cache[key] = np.array([self.domain.evaluate(st, q) for st in self.strategies])
        return self.cache[key]

    def choose(self, p, allowed: np.ndarray) -> int:
        """τ: the strategy of least evaluated cost among those whose W contains g'."""
        return int(np.where(allowed, self.costs(p), np.inf).argmin())


# -- the experiment ----------------------------------------------------------------------------
class Setup:
    """The experiment section of config/uam.yaml, validated."""

    def __init__(self, cfg: dict, candidates: np.ndarray, where: str = 'uam.experiment'):
        self.minutes = need_in(cfg, 'minutes', int, where, 1)      # counts >= 1
        self.runs = need_in(cfg, 'runs', int, where, 1)
        self.seed = need_in(cfg, 'seed', int, where, 0)             # numpy seeds are >= 0
        self.initial = need(cfg, 'initial', int, where)
        self.change_at = need(cfg, 'change_at', int, where)
        self.return_at = need(cfg, 'return_at', int, where)
        self.changed = probability(need(cfg, 'changed', list, where), f'{where}.changed')
        self.forgetting = need(cfg, 'forgetting', float, where)
        self.prior = np.asarray(need(cfg, 'prior', list, where), dtype=float)
        self.window = need_in(cfg, 'window', int, where, 1)
        if not 0 <= self.initial < len(candidates):
            raise ConfigError(f'config key {where}.initial must index a candidate, '
                              f'got {self.initial}')
        if not 0 < self.change_at < self.return_at <= self.minutes:
            raise ConfigError(f'config keys {where}.change_at < return_at <= minutes required')
        if not 0 < self.forgetting <= 1:
            raise ConfigError(f'config key {where}.forgetting must be in (0, 1]')
        if self.prior.shape != (4,) or np.any(self.prior <= 0):
            raise ConfigError(f'config key {where}.prior must be 4 positive pseudo-counts')
        if np.any(np.all(np.abs(candidates - self.changed) < 1e-9, axis=1)):
            raise ConfigError(f'config key {where}.changed must not be a candidate')
        self.p0 = candidates[self.initial]

    def true_p(self) -> np.ndarray:
        """[minutes, 4]: the true request distribution at each minute."""
        t = np.arange(self.minutes)
        during = (t >= self.change_at) & (t < self.return_at)
        return np.where(during[:, None], self.changed, self.p0)

    def phases(self) -> dict:
        return {'before': (0, self.change_at), 'during': (self.change_at, self.return_at),
                'after': (self.return_at, self.minutes)}


class _Fixed:
    """A policy that follows one strategy per phase (uninformed: one; re-synthesis: three)."""

    def __init__(self, strategies, phase_of):
        self.strategies, self.phase_of, self.m = strategies, phase_of, None
        self.current = None

    def action(self, t, g, e):
        st = self.strategies[self.phase_of(t)]
        if st is not self.current:                      # a (re-)synthesized strategy starts
            self.current, self.m = st, np.full(len(g), st.initial_memory)
        a = st.action[self.m, g, e]
        self._next_m = st.memory[self.m, g, e]
        return a

    def after(self, t, g, e, a, g2, e_raw):
        self.m = self._next_m


class _Switching:
    """τ over the candidates at the estimate; θ and the memory rule from the
    :class:`~rsr_ros.core.controller.SwitchedController`, vectorised over the runs."""

    def __init__(self, domain, strategies, winning, costs: CostTable, setup: Setup, runs: int):
        self.ctl = SwitchedController(strategies, Tables(winning, domain.spec.guarantees),
                                      domain.game)
        self.tables = self.ctl.tables
        self.costs = costs
        self.est = DirichletEstimator(setup.prior, setup.forgetting, runs)
        g0 = int(np.flatnonzero(domain.game.init)[0])
        first = costs.choose(self.est.mean()[0], self.tables.winners[g0])   # τ(ε, p̂_0)
        self.active = np.full(runs, first)
        self.memory = self.ctl.initial[self.active]
        self.V = np.full(runs, self.tables.full)
        self._next_memory = self.memory
        self.estimates, self.switch_times = [], []

    def action(self, t, g, e):
        a, self._next_memory = self.ctl.move_many(self.active, self.memory, g, e)
        return a

    def after(self, t, g, e, a, g2, e_raw):
        p_hat = self.est.update(e_raw)
        self.estimates.append(p_hat.mean(axis=0))
        region = np.array([self.costs.choose(p_hat[r], self.tables.winners[g2[r]])
                           for r in range(len(g2))])
        V, i, m = self.ctl.switch_many(self.V, self.active, self._next_memory, g, g2, region)
        for r in np.flatnonzero(i != self.active):
            self.switch_times.append((int(r), t + 1, int(self.active[r]), int(i[r])))
        self.V, self.active, self.memory = V, i, m


def simulate(domain, policy, arrivals: np.ndarray) -> dict:
    """Run ``policy`` on the request streams arrivals [T, runs]; per-aircraft delays by FIFO."""
    game, spec, f = domain.game, domain.spec, domain.fields
    T, runs = arrivals.shape
    R = domain.hub.R
    g = np.full(runs, int(np.flatnonzero(game.init)[0]))
    queue = np.full((runs, N_PORTS, R), -1, dtype=np.int64)    # arrival minutes, FIFO
    total = np.zeros((T, N_PORTS))
    count = np.zeros((T, N_PORTS))
    unmet = np.zeros((runs, N_PORTS), dtype=np.int64)
    worst_unmet = np.zeros(N_PORTS, dtype=np.int64)
    F = np.array(spec.guarantees)
    unsafe = diverted = 0
    rows = np.arange(runs)
    for t in range(T):
        e_raw = arrivals[t]
        ok = spec.env_safe[g, e_raw]
        e = np.where(ok, e_raw, NONE)
        diverted += int((~ok).sum())
        r = rows[~ok]                                          # turned away: charged H
        np.add.at(total, (t, e_raw[r]), domain.hub.H)
        np.add.at(count, (t, e_raw[r]), 1)
        a = policy.action(t, g, e)
        legal = (a != NO_ACTION) & spec.sys_safe[g, e, np.clip(a, 0, HOLD)]
        unsafe += int((~legal).sum())
        a = np.where(legal, a, HOLD)
        r = rows[e != NONE]
        queue[r, e[r], f['n'][g[r], e[r]]] = t
        r = rows[a != HOLD]
        v = a[r]
        born = queue[r, v, 0]
        np.add.at(total, (born, v), t - born)
        np.add.at(count, (born, v), 1)
        queue[r, v, :-1] = queue[r, v, 1:]
        queue[r, v, -1] = -1
        g2 = game.delta[g, e, a]
        policy.after(t, g, e, a, g2, e_raw)
        unmet = np.where(F[:, g2].T, 0, unmet + 1)
        worst_unmet = np.maximum(worst_unmet, unmet.max(axis=0))
        g = g2
    if not np.array_equal((queue >= 0).sum(axis=2), f['n'][g]):
        raise VerificationError('internal: aircraft queues disagree with the game state')
    r, v, k = np.nonzero(queue >= 0)                           # still waiting: censored
    np.add.at(total, (queue[r, v, k], v), T - queue[r, v, k])
    np.add.at(count, (queue[r, v, k], v), 1)
    return {'total': total, 'count': count, 'unsafe': unsafe, 'diverted': diverted,
            'worst_unmet': worst_unmet.tolist()}


def weighted_delay(sim: dict, P: np.ndarray, lo: int, hi: int) -> tuple[float, list, list]:
    """max_i q_i·(mean delay of aircraft arriving at V_i in [lo, hi)), with q the true p."""
    tot, cnt = sim['total'][lo:hi].sum(0), sim['count'][lo:hi].sum(0)
    delay = np.where(cnt > 0, tot / np.maximum(cnt, 1), 0.0)
    q = P[lo:hi, :N_PORTS].mean(0)
    return float((q * delay).max()), delay.tolist(), (q * delay).tolist()


def series(sim: dict, P: np.ndarray, window: int) -> np.ndarray:
    """The plotted curve: max_i q_i(t)·delay_i over a centred window of arrival minutes."""
    k = np.ones(window)
    tot = np.stack([np.convolve(sim['total'][:, i], k, 'same') for i in range(N_PORTS)], 1)
    cnt = np.stack([np.convolve(sim['count'][:, i], k, 'same') for i in range(N_PORTS)], 1)
    delay = np.where(cnt > 0, tot / np.maximum(cnt, 1), 0.0)
    return (P[:, :N_PORTS] * delay).max(axis=1)


def run(domain, out_png: str, summary_path: str, runs: int | None = None,
        seed: int | None = None, bundle_path: str | None = None, progress=None,
        library: dict | None = None, synthesis: SynthesisCache | None = None) -> dict:
    """The whole experiment; writes the figure and the summary JSON, returns the summary.

    ``library``: keywords of the library policy (``uam_library.LibraryPolicy``: distance_tv,
    grid, cap, adopt_after), default its constants; ``synthesis``: where its strategies come
    from (default a worker process for the domain, started here and ended at the end).
    """
    say = progress or (lambda _msg: None)
    t_start = time.perf_counter()
    setup = Setup(domain.experiment_cfg, domain.candidates)
    setup.runs = runs = setup.runs if runs is None else runs
    seed = setup.seed if seed is None else seed
    b, strategies, uni = load_strategies(domain, bundle_path, say)
    cpu0 = uam_library.ended_children_cpu()
    cache = synthesis or uam_library.worker_cache(domain)     # starts now: it builds the game
    try:
        summary = _run(domain, setup, b, strategies, uni, cache, library or {}, runs, seed,
                       say)
    finally:
        if synthesis is None:
            cache.close()
    if synthesis is None:                   # the worker processes, killed ones too
        summary['library']['worker_cpu_seconds'] = round(
            uam_library.ended_children_cpu() - cpu0, 2)
    summary['figure'] = out_png
    plot(out_png, summary.pop('_plot'), runs)
    summary['wall_seconds'] = round(time.perf_counter() - t_start, 2)
    with open(summary_path, 'w', encoding='utf-8') as fh:
        json.dump(summary, fh, indent=2)
        fh.write('\n')
    if summary['violations']['total']:
        raise VerificationError(f'{summary["violations"]["total"]} safety/liveness violations '
                                f'in the runs (see {summary_path})')
    return summary


def _run(domain, setup, b, strategies, uni, cache, library, runs, seed, say) -> dict:
    """The policies' simulations and the summary (its ``_plot`` entry: the figure's data)."""
    P = setup.true_p()
    say('re-synthesis: the same search at the true p of each phase')
    t = time.perf_counter()
    re_p0, re_p1 = domain.synthesize(setup.p0), domain.synthesize(setup.changed)
    resynth_seconds = (time.perf_counter() - t) / 2
    for st, what in ((re_p0, 're-synthesis at p0'), (re_p1, 're-synthesis at the changed p')):
        verified(domain, st, what)
    say('worst-case unmet stretches of every closed loop (for the run checks)')
    bounds = {'switching': loop_bounds(domain, strategies, switched=True),
              'uninformed': loop_bounds(domain, [uni], switched=False)}
    b0, b1 = loop_bounds(domain, [re_p0], False), loop_bounds(domain, [re_p1], False)
    bounds['re-synthesis'] = [x + y for x, y in zip(b0, b1)]   # a wait spans ≤ one change
    rng = np.random.default_rng(seed)
    u = rng.random((setup.minutes, runs))
    arrivals = (u[:, :, None] >= np.cumsum(P, axis=1)[:, None, :N_PORTS]).sum(axis=2)
    costs = CostTable(domain, strategies, domain.search.cost_grid)
    winning = [b.winning(i) for i in range(len(strategies))]
    sims, sw, lib = {}, None, None
    for name in POLICIES:
        say(f'simulating {name}: {runs} runs × {setup.minutes} minutes')
        t = time.perf_counter()
        if name == 'switching':
            sw = pol = _Switching(domain, strategies, winning, costs, setup, runs)
        elif name == 'library':
            lib = pol = uam_library.LibraryPolicy(
                domain, b, strategies, winning, costs,
                DirichletEstimator(setup.prior, setup.forgetting, runs), cache,
                uam_library.warmup_minutes(setup.forgetting), **library)
        elif name == 're-synthesis':
            pol = _Fixed([re_p0, re_p1], lambda tt: int(setup.change_at <= tt < setup.return_at))
        else:
            pol = _Fixed([uni], lambda _t: 0)
        sims[name] = simulate(domain, pol, arrivals)
        sims[name]['seconds'] = time.perf_counter() - t
    say(f'liveness bound of the library policy over its {len(lib.strategies)} strategies')
    bounds['library'] = library_bound(domain, lib.strategies, lib.winning)
    curves = {name: series(sims[name], P, setup.window) for name in POLICIES}
    summary = _summary(domain, setup, b, sims, bounds, sw, costs, P, seed, re_p0, re_p1, uni,
                       strategies, resynth_seconds)
    summary['library'] = uam_library.summary(domain, lib, cache, setup.phases(),
                                             setup.changed)
    summary['_plot'] = {'P': P, 'curves': curves, 'estimate': np.array(sw.estimates),
                        'switches': [s for s in sw.switch_times if s[0] == 0],
                        'adoptions': [a[1] for a in lib.adoptions if a[0] == 0]}
    return summary


def _summary(domain, setup, b, sims, bounds, sw, costs, P, seed, re_p0, re_p1, uni,
             strategies, resynth_seconds) -> dict:
    phases = {}
    for ph, (lo, hi) in setup.phases().items():
        p = P[lo]
        row = {'minutes': [lo, hi], 'p': p.tolist()}
        for name in POLICIES:
            cost, delay, wdel = weighted_delay(sims[name], P, lo, hi)
            row[name] = {'max_weighted_delay': round(cost, 4),
                         'mean_delay': [round(x, 3) for x in delay],
                         'weighted_delay': [round(x, 4) for x in wdel]}
        exact = {'re-synthesis': domain.evaluate(re_p1 if ph == 'during' else re_p0, p),
                 'uninformed': domain.evaluate(uni, p)}
        exact.update({f'candidate {i + 1}': domain.evaluate(st, p)
                      for i, st in enumerate(strategies)})
        row['stationary_cost'] = {k: round(v, 4) for k, v in exact.items()}
        phases[ph] = row
    sw_counts = np.bincount([s[0] for s in sw.switch_times], minlength=setup.runs)
    worst = {name: sims[name]['worst_unmet'] for name in POLICIES}
    live = {name: int(sum(w > bd for w, bd in zip(worst[name], bounds[name])))
            for name in POLICIES}
    unsafe = {name: sims[name]['unsafe'] for name in POLICIES}
    lb = domain.lower_bound(setup.changed)
    c1 = domain.evaluate(re_p1, setup.changed)
    return {
        'note': 'C(rho, p) = max_i delay(V_i, rho)*q_i is not linear in p (Assumption 2 '
                'fails): no Theorem-1 bounds; theta still guarantees phi',
        'runs': setup.runs, 'minutes': setup.minutes, 'seed': seed,
        'hub': domain.hub.as_dict(),
        'game': {'states': domain.game.num_states, 'inputs': domain.game.num_inputs,
                 'outputs': domain.game.num_outputs},
        'candidates': b['candidates'], 'costs': b['costs'], 'changed_p': setup.changed.tolist(),
        'estimator': {'forgetting': setup.forgetting, 'prior': setup.prior.tolist()},
        'phases': phases,
        'resynthesis': {'seconds_per_search': round(resynth_seconds, 3),
                        'changed_p_strategy': domain.describe(re_p1),
                        'changed_p_cost': round(c1, 9), 'changed_p_lower_bound': round(lb, 9),
                        'changed_p_relative_gap': round(c1 / lb - 1, 9)},
        'switching': {'switches_per_run_mean': round(float(sw_counts.mean()), 2),
                      'switches_per_run_max': int(sw_counts.max()),
                      'switches_run1': [[t, i + 1, j + 1] for r, t, i, j in sw.switch_times
                                        if r == 0],
                      'tau_cost_evaluations': len(costs.cache) * len(strategies)},
        'violations': {'safety': unsafe, 'liveness': live,
                       'total': int(sum(unsafe.values()) + sum(live.values())),
                       'worst_unmet_minutes': worst, 'proved_bound_minutes': bounds},
        'diverted': {name: sims[name]['diverted'] for name in POLICIES},
        'simulation_seconds': {name: round(sims[name]['seconds'], 2) for name in POLICIES},
    }
