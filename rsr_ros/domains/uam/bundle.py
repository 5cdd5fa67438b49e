"""The UAM bundle (``strategies/uam/bundle.json``): verified candidates, their costs, θ's loop.

Every strategy, and the switched closed loop of the candidates under θ with adversarial
switching (``rsr_ros.core.verify_switching``), passes the independent checker before the
bundle is returned.  The cost is not linear in p, so the bundle has no ℓ, ε or polytopes;
``costs[i][j]`` is C(ρ_i, p_j).  Deterministic: no timings inside.
"""
from __future__ import annotations

import numpy as np

from rsr_ros.bundle import format as bundles
from rsr_ros.core.check import check_strategy, strategy_region
from rsr_ros.core.game import Strategy
from rsr_ros.core.verify_switching import switched_loop
from rsr_ros.domains.protocol import Domain, Progress
from rsr_ros.domains.synthesis import config_digest, game_summary
from rsr_ros.errors import Unrealizable, VerificationError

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
