"""The UAM bundle (``strategies/uam/bundle.json``): verified candidates, their costs, θ's loop.

Every strategy, and the switched closed loop of the candidates under θ with adversarial
switching (``rsr_ros.core.verify_switching``), passes the independent checker before the
bundle is returned.  The cost is not linear in p, so the bundle has no ℓ, ε or polytopes;
``costs[i][j]`` is C(ρ_i, p_j).  Deterministic: no timings inside, so :func:`rederive`
recomputes every field of a loaded one (exact synthesis again included).
"""
from __future__ import annotations

import numpy as np

from rsr_ros.bundle import format as bundles
from rsr_ros.core.check import check_strategy, strategy_region
from rsr_ros.core.game import Strategy
from rsr_ros.core.verify_switching import switched_loop
from rsr_ros.domains.protocol import config_digest, Domain, game_summary, Progress
from rsr_ros.domains.rederive import same_numbers, same_tree, same_value
from rsr_ros.errors import BundleError, Unrealizable, VerificationError

#: Costs, bounds and gaps are written with this many decimals (a stable, diffable bundle).
DECIMALS = 9
#: The uninformed strategy's entry is filed under this (uniform) p.
UNIFORM = [0.25] * 4


def verified(domain: Domain, strategy: Strategy, what: str) -> np.ndarray:
    """W of a strategy after the independent checker accepts it from every initial state."""
    res = check_strategy(domain.game, domain.spec, strategy, domain.game.init)
    if not res.ok:
        raise VerificationError(f'{what} fails the checker: {res.message}')
    return strategy_region(domain.game, domain.spec, strategy)


def _rounded(d: dict) -> dict:
    def one(v):
        if isinstance(v, float):
            return round(v, DECIMALS)
        return [one(x) for x in v] if isinstance(v, list) else v
    return {k: one(v) for k, v in d.items()}


def _row(costs) -> list[float]:
    return [round(float(c), DECIMALS) for c in costs]


def build_bundle(domain, progress: Progress | None = None) -> dict:
    """The complete bundle dict of a :class:`rsr_ros.domains.uam.UAM` domain."""
    say = progress or (lambda _msg: None)
    W = domain.win
    if not W[domain.game.init].all():
        raise Unrealizable('the UAM specification is unrealizable from the empty hub')
    cand = np.asarray(domain.candidates, dtype=float)
    strategies, entries = [], []
    for i, p in enumerate(cand):
        say(f'strategy {i + 1}/{len(cand)}: exact synthesis ({domain.cost} reading) at '
            f'p = {p.tolist()}')
        st, trace = domain.synthesize(p, with_costs=True)
        win = verified(domain, st, f'strategy {i + 1}')
        lb = domain.lower_bound(p)
        perf = domain.performance(st, p)
        cost = domain.evaluate(st, p)
        strategies.append(st)
        entries.append(bundles.strategy_entry(
            i, p, st, win, describe=domain.describe(st), **domain.details(st),
            performance=_rounded(perf), cost=round(cost, DECIMALS),
            lower_bound=round(lb, DECIMALS), gap=round(cost - lb, DECIMALS),
            relative_gap=round(cost / lb - 1, DECIMALS) if lb > 0 else 0.0,
            synthesis_trace=[_rounded(t) for t in trace]))
    say('uninformed strategy (plain GR(1) synthesis)')
    uni = domain.uninformed()
    uni_win = verified(domain, uni, 'the uninformed strategy')
    C = [_row(domain.costs(st)) for st in strategies]
    say('switched loop of the candidates under θ (adversarial switching)')
    loop = switched_loop(domain.game, domain.spec, strategies, [W] * len(strategies))
    if not loop.ok:
        raise VerificationError(f'switched UAM loop fails: {loop.result.message}')
    game = game_summary(domain)
    game.update(hub=domain.hub.as_dict(), winning_region=int(W.sum()),
                realizable=True, env_liveness_assumptions=0)
    return {
        'schema_version': bundles.SCHEMA_VERSION, 'domain': domain.name,
        'labels': list(domain.labels), 'candidates': cand.tolist(), 'costs': C,
        'costs_meaning': domain.costs_meaning,
        'assumption2': domain.assumption2,
        'no_bounds': 'C = max_i delay_i * q_i is not linear in p: no Theorem-1 bounds',
        'strategies': entries,
        'uninformed': {**bundles.strategy_entry(-1, UNIFORM, uni, uni_win,
                                                describe=domain.describe(uni)),
                       'costs': _row(domain.costs(uni))},
        'switched_loop': {'ok': True, 'nodes': loop.num_nodes, 'edges': loop.num_edges,
                          'message': loop.result.message},
        'cost': domain.cost, 'exact': domain.exact.as_dict(),
        'game': game, 'config_sha256': config_digest(domain),
    }


def rederive(domain, bundle, strategies: list) -> None:
    """The UAM fields of a bundle, re-derived (``Domain.rederive_claims``; the common ones
    are ``rsr_ros.domains.rederive``'s): the cost reading, the exact search's parameters,
    the hub, each candidate's cost, performance, lower bound and gaps at p_i, the
    uninformed strategy (plain GR(1) synthesis again), the switched loop of the candidates
    under θ and, by exact synthesis at each p_i (deterministic), each table with its
    ``describe``, ``params`` and ``synthesis_trace``.  Cheapest first."""
    same_value('cost', bundle.get('cost'), domain.cost)
    if 'exact' in bundle:
        same_tree('exact', bundle['exact'], domain.exact.as_dict())
    game, W = bundle['game'], domain.win
    for key, value in (('hub', domain.hub.as_dict()), ('winning_region', int(W.sum())),
                       ('realizable', True), ('env_liveness_assumptions', 0)):
        if key in game:
            same_tree(f'game.{key}', game[key], value)
    P = np.asarray(domain.candidates, dtype=float)
    for i, (st, p) in enumerate(zip(strategies, P)):
        entry, where = bundle['strategies'][i], f'strategies[{i}]'
        cost, lb = domain.evaluate(st, p), domain.lower_bound(p)
        claims = {'cost': round(cost, DECIMALS), 'lower_bound': round(lb, DECIMALS),
                  'gap': round(cost - lb, DECIMALS),
                  'relative_gap': round(cost / lb - 1, DECIMALS) if lb > 0 else 0.0}
        for key, value in claims.items():
            if key in entry:
                same_numbers(f'{where}.{key}', entry[key], value)
        if 'performance' in entry:
            same_tree(f'{where}.performance', entry['performance'],
                      _rounded(domain.performance(st, p)))
    if 'uninformed' in bundle:
        _uninformed(domain, bundle['uninformed'])
    if 'switched_loop' in bundle:
        loop = switched_loop(domain.game, domain.spec, strategies, [W] * len(strategies))
        same_tree('switched_loop', {k: bundle['switched_loop'].get(k)
                                    for k in ('ok', 'nodes', 'edges')},
                  {'ok': loop.ok, 'nodes': loop.num_nodes, 'edges': loop.num_edges})
    for i, (st, p) in enumerate(zip(strategies, P)):
        entry, where = bundle['strategies'][i], f'strategies[{i}]'
        made, trace = domain.synthesize(p, with_costs=True)
        if not (np.array_equal(made.action, st.action) and np.array_equal(made.memory, st.memory)
                and made.initial_memory == st.initial_memory):
            raise BundleError(f'{where}.action: the table is not what exact synthesis at '
                              f'p_{i + 1} = {p.tolist()} gives (re-run `rsr synth`)')
        same_value(f'{where}.describe', entry.get('describe'), domain.describe(made))
        for key, value in domain.details(made).items():
            if key in entry:
                same_tree(f'{where}.{key}', entry[key], value)
        if 'synthesis_trace' in entry:
            same_tree(f'{where}.synthesis_trace', entry['synthesis_trace'],
                      [_rounded(t) for t in trace])


def _uninformed(domain, entry: dict) -> None:
    """The uninformed entry: the table plain GR(1) synthesis gives, its W, costs, words."""
    uni = domain.uninformed()
    table = Strategy(action=bundles.decode_table(entry['action'], 'uninformed.action'),
                     memory=bundles.decode_table(entry['next_memory'], 'uninformed.next_memory'),
                     initial_memory=int(entry['initial_memory']))
    if not (np.array_equal(uni.action, table.action) and np.array_equal(uni.memory, table.memory)
            and uni.initial_memory == table.initial_memory):
        raise BundleError('uninformed.action: the table is not what plain GR(1) synthesis '
                          'gives (re-run `rsr synth`)')
    win = np.zeros(domain.game.num_states, dtype=bool)
    win[np.asarray(entry['winning'], dtype=np.int64)] = True
    if not np.array_equal(win, strategy_region(domain.game, domain.spec, uni)):
        raise BundleError("uninformed.winning: not the strategy's region by the checker")
    same_value('uninformed.describe', entry.get('describe'), domain.describe(uni))
    if 'costs' in entry:
        same_numbers('uninformed.costs', entry['costs'], _row(domain.costs(uni)))
