"""Exact UAM synthesis (rsr_ros.domains.uam.lp): bounded-wait LP against brute force, the
LP value against the exact chain of its derandomised strategy, the checker, and the
worst-case reading against enumeration — on tiny hubs so that it all runs in seconds."""
import itertools

import numpy as np
import pytest

from rsr_ros.core.check import check_strategy, strategy_region
from rsr_ros.core.game import Strategy
from rsr_ros.domains.uam import fifo_table
from rsr_ros.domains.uam import lp as L
from rsr_ros.domains.uam import performance
from rsr_ros.domains.uam import worst_case as W
from rsr_ros.domains.uam.game import build_game, Hub, NONE

#: Costs computed two ways agree this closely.
TOL = 1e-7
#: Squarings of the lazy chain in the brute force (P^(2^k) reaches its limit).
SQUARINGS = 14
TINY = {'max_requests': 2, 'max_landings': 1, 'landing_minutes': 1, 'age_cap': 1,
        'diversion_minutes': 5}
SMALL = {'max_requests': 2, 'max_landings': 1, 'landing_minutes': 2, 'age_cap': 2,
         'diversion_minutes': 15}
P_TINY = np.array([0.45, 0.25, 0.1, 0.2])


def _hub(cfg):
    hub = Hub(cfg)
    game, spec, fields = build_game(hub)
    return hub, game, spec, fields


def brute_force(hub, game, spec, fields, product, p):
    """Enumerate every deterministic product policy: min of max_i (L_i + q_i P(full) H).

    By the limit of the lazy chain from the initial node (dense, batched), no LP.
    """
    q = L.effective_q(spec, p)[product.state]
    slots = [(v, e) for v in np.flatnonzero(product.win) for e in range(4) if q[v, e] > 0]
    options = [np.flatnonzero(product.ok[v, e]) for v, e in slots]
    V = len(product.state)
    choices = np.array(list(itertools.product(*options)))            # [N, slots]
    P = np.zeros((len(choices), V, V))
    for k, (v, e) in enumerate(slots):
        np.add.at(P, (np.arange(len(choices)), v, product.succ[v, e, choices[:, k]]), q[v, e])
    P = 0.5 * (P + np.eye(V))
    for _ in range(SQUARINGS):
        P = P @ P
    pi = P[:, L.init_node(game, product)]                             # [N, V]
    n = fields['n'][product.state]
    full = (n.sum(1) >= hub.R).astype(float)
    cost = (pi @ n + np.outer(pi @ full, p[:3] * hub.H)).max(axis=1)
    return float(cost.min())


def test_lp_matches_brute_force_and_its_derandomised_strategy():
    hub, game, spec, fields = _hub(TINY)
    product = L.build_product(game, spec, fields, hub, [1, 1, 1])
    val, y = L.product_lp(game, spec, fields, hub, product, P_TINY)
    brute = brute_force(hub, game, spec, fields, product, P_TINY)
    assert val <= brute + TOL
    policy, mixed = L.derandomise(spec, fields, product, y)
    st = L.to_strategy(game, spec, fields, hub, product, policy, fifo_table(spec, fields), {})
    exact = performance(game, spec, fields, hub, st, P_TINY)['cost']
    assert mixed == 0 and abs(exact - val) < TOL and abs(exact - brute) < TOL
    assert W.worst_waits(game, spec, st).max() <= 1


@pytest.mark.parametrize('p', [[0.2, 0.2, 0.2, 0.4], [0.45, 0.1, 0.1, 0.35]])
def test_bounded_wait_strategy_is_exact_verified_and_above_the_bound(p):
    hub, game, spec, fields = _hub(SMALL)
    p = np.asarray(p)
    fifo = fifo_table(spec, fields)
    prev = np.inf
    for d in (3, 4, 5, 6):
        product = L.build_product(game, spec, fields, hub, [d] * 3)
        val, y = L.product_lp(game, spec, fields, hub, product, p)
        assert val <= prev + TOL                      # a looser bound never costs more
        prev = val
        policy, mixed = L.derandomise(spec, fields, product, y)
        st = L.to_strategy(game, spec, fields, hub, product, policy, fifo, {})
        exact = performance(game, spec, fields, hub, st, p)['cost']
        assert exact >= val - TOL
        if mixed == 0:
            assert abs(exact - val) < 1e-6           # the LP vertex is the strategy
        assert check_strategy(game, spec, st, game.init).ok
        assert strategy_region(game, spec, st).all()  # the FIFO fallback: wins everywhere
        assert (W.worst_waits(game, spec, st) <= d).all()


def _realizable(hub, game, spec, fields, bounds):
    """Independent safety solver on explicit (state, counters) tuples (sets, no arrays)."""
    S, E, A = game.delta.shape
    a = fields['a']
    nodes = set()
    todo = [(int(np.flatnonzero(game.init)[0]), (0, 0, 0))]
    edges = {}
    while todo:
        node = todo.pop()
        if node in nodes:
            continue
        nodes.add(node)
        s, c = node
        for e in range(E):
            if not spec.env_safe[s, e]:
                continue
            for act in range(A):
                if not spec.sys_safe[s, e, act]:
                    continue
                s2 = int(game.delta[s, e, act])
                c2 = tuple(0 if a[s2, i] == 0 else c[i] + 1 for i in range(3))
                if all(c2[i] <= bounds[i] for i in range(3)):
                    edges.setdefault((node, e), []).append((s2, c2))
                    todo.append((s2, c2))
    win = set(nodes)
    while True:
        keep = {v for v in win if all(
            any(w in win for w in edges.get((v, e), []))
            for e in range(E) if spec.env_safe[v[0], e])}
        if keep == win:
            return (int(np.flatnonzero(game.init)[0]), (0, 0, 0)) in win
        win = keep


def test_worst_case_reading_matches_enumeration():
    hub, game, spec, fields = _hub(SMALL)
    cap = 4
    for p in ([0.2, 0.2, 0.2, 0.4], [0.45, 0.1, 0.1, 0.35], [0.1, 0.6, 0.05, 0.25]):
        p = np.asarray(p)
        best = min(max(p[i] * b[i] for i in range(3))
                   for b in itertools.product(range(cap + 1), repeat=3)
                   if _realizable(hub, game, spec, fields, b))
        st, value, bounds = W.worst_case_search(game, spec, fields, hub, p,
                                                fifo_table(spec, fields), cap)
        assert abs(value - best) < TOL
        waits = W.worst_waits(game, spec, st)
        assert abs((p[:3] * waits).max() - best) < TOL and (waits <= bounds).all()
        assert check_strategy(game, spec, st, game.init).ok


def test_worst_waits_of_fifo_match_a_bounded_search():
    """worst_waits against an exhaustive walk over every input sequence of length 12."""
    hub, game, spec, fields = _hub(TINY)
    fifo = fifo_table(spec, fields)
    st = Strategy.memoryless(fifo)
    longest = np.zeros(3)
    frontier = {(int(np.flatnonzero(game.init)[0]), (0, 0, 0))}
    for _ in range(12):
        nxt = set()
        for s, c in frontier:
            for e in range(4):
                if spec.env_safe[s, e] or e == NONE:
                    s2 = int(game.delta[s, e, fifo[s, e]])
                    c2 = tuple(0 if fields['a'][s2, i] == 0 else c[i] + 1 for i in range(3))
                    longest = np.maximum(longest, c2)
                    nxt.add((s2, c2))
        frontier = nxt
    assert (W.worst_waits(game, spec, st) == longest).all()


MEDIUM = {'max_requests': 3, 'max_landings': 1, 'landing_minutes': 2, 'age_cap': 3,
          'diversion_minutes': 15}
#: The fast path (column generation) and HiGHS on the sparse LP agree this closely.
VALUE_TOL = 1e-9


@pytest.mark.parametrize('cfg', [SMALL, MEDIUM])
def test_column_generation_equals_the_lp_and_its_strategy_is_verified(cfg):
    """The fast path's value (lp_value, exact_policy) against HiGHS on product_lp (the slow
    path) on the liveness-free product and every bounded-wait product, d = 3..6."""
    hub, game, spec, fields = _hub(cfg)
    fifo = fifo_table(spec, fields)
    for p in ([0.2, 0.2, 0.2, 0.4], [0.45, 0.1, 0.1, 0.35], [0.5, 0.0, 0.0, 0.5]):
        p = np.asarray(p)
        free = L.free_product(game, spec, hub)
        bound = L.lp_value(game, spec, fields, hub, free, p)
        assert abs(bound - L.product_lp(game, spec, fields, hub, free, p)[0]) < VALUE_TOL
        for d in (3, 4, 5, 6):
            product = L.build_product(game, spec, fields, hub, [d] * 3)
            val, policy, _mixed = L.exact_policy(game, spec, fields, hub, product, p)
            slow, _y = L.product_lp(game, spec, fields, hub, product, p)
            assert val == slow or abs(val - slow) < VALUE_TOL
            if policy is None:
                continue
            assert val >= bound - VALUE_TOL
            st = L.to_strategy(game, spec, fields, hub, product, policy, fifo, {})
            assert performance(game, spec, fields, hub, st, p)['cost'] >= val - TOL
            assert check_strategy(game, spec, st, game.init).ok
            assert (W.worst_waits(game, spec, st) <= d).all()


SEARCH = {'d_start': 4, 'd_max': 12, 'tol': 1e-6, 'stall_tol': 1e-3, 'stall_steps': 2,
          'growth': 0.5}


def test_fast_and_slow_paths_trace_the_same_bounds_and_values():
    """bounded_wait_search on every path (cg, the previous cg-cold, and HiGHS with
    max-probability rounding) raises the same bounds d through the same LP values, which
    never rise; the strategy is the last LP's, derandomised, verified, and no cheaper than
    the bound."""
    hub, game, spec, fields = _hub(MEDIUM)
    fifo = fifo_table(spec, fields)
    p = np.array([0.3, 0.15, 0.15, 0.4])
    bound = L.lp_value(game, spec, fields, hub, L.free_product(game, spec, hub), p)

    def cost(st):
        return performance(game, spec, fields, hub, st, p)['cost']
    runs = {m: L.bounded_wait_search(game, spec, fields, hub, p, bound, fifo, cost, method=m,
                                     **SEARCH) for m in L.METHODS}
    (fast_st, fast), (slow_st, slow) = runs['cg'], runs['highs']
    for other in (slow, runs['cg-cold'][1]):
        assert [t['d'] for t in fast] == [t['d'] for t in other]
        for t, u in zip(fast, other):
            assert (t['lp'] is None) == (u['lp'] is None)
            assert t['lp'] is None or abs(t['lp'] - u['lp']) < VALUE_TOL
    values = [t['lp'] for t in fast if t['lp'] is not None]
    assert all(b <= a + VALUE_TOL for a, b in zip(values, values[1:]))
    for st in (fast_st, slow_st, runs['cg-cold'][0]):
        assert st.meta['d'] == fast[-1]['d'] and st.meta['stop'] in ('met', 'stalled', 'cap')
        assert st.meta['lp_value'] >= bound - VALUE_TOL
        assert cost(st) >= st.meta['lp_value'] - VALUE_TOL
        assert check_strategy(game, spec, st, game.init).ok
    assert abs(cost(fast_st) - fast[-1]['exact']) < TOL


def test_a_strategy_maps_back_to_its_product_policy():
    """strategy_nodes + seed_policy invert to_strategy: the product policy is recovered at
    every node the strategy reaches; a product with a smaller bound does not admit it whole,
    and one whose nodes all exist admits it (the rest plays the most urgent grant)."""
    hub, game, spec, fields = _hub(MEDIUM)
    p = np.array([0.3, 0.15, 0.15, 0.4])
    product = L.build_product(game, spec, fields, hub, [6, 6, 6])
    _val, policy, _mixed = L.exact_policy(game, spec, fields, hub, product, p)
    st = L.to_strategy(game, spec, fields, hub, product, policy, fifo_table(spec, fields), {})
    state, excess, rows = L.strategy_nodes(game, spec, fields, st)
    v = L.node_of(product, hub.K, state, excess)
    assert (v >= 0).all() and len(np.unique(v)) == len(v)
    seed = L.seed_policy(fields, hub.K, product, state, excess, rows, whole=True)
    live = spec.env_safe[product.state[v]]
    assert (seed[v][live] == policy[v][live]).all()
    urgent = L.urgent_policy(fields, product)
    rest = np.setdiff1d(np.flatnonzero(product.win), v)
    assert (seed[rest] == urgent[rest]).all()
    small = L.build_product(game, spec, fields, hub, [4, 4, 4])
    assert L.seed_policy(fields, hub.K, small, state, excess, rows, whole=True) is None
    bigger = L.build_product(game, spec, fields, hub, [7, 6, 8])
    assert L.seed_policy(fields, hub.K, bigger, state, excess, rows, whole=True) is not None


def test_warm_search_gives_the_same_values_and_a_verified_strategy(monkeypatch):
    """Seeded with strategies already held (the cold run's own, and one at another p), the
    search raises the same bounds through the same LP values, and its strategy passes the
    checker at a cost no lower than its LP value; the own strategy seeds the last LP."""
    hub, game, spec, fields = _hub(MEDIUM)
    fifo = fifo_table(spec, fields)
    p = np.array([0.3, 0.15, 0.15, 0.4])
    bound = L.lp_value(game, spec, fields, hub, L.free_product(game, spec, hub), p)

    def cost(st):
        return performance(game, spec, fields, hub, st, p)['cost']
    cold_st, cold = L.bounded_wait_search(game, spec, fields, hub, p, bound, fifo, cost,
                                          **SEARCH)
    other, _ = L.bounded_wait_search(game, spec, fields, hub, [0.1, 0.4, 0.1, 0.4], bound,
                                     fifo, cost, **SEARCH)
    seeded, solve = [], L.solve_product

    def spy(*args):
        seeded.append(len(args[-1]))
        return solve(*args)
    monkeypatch.setattr(L, 'solve_product', spy)
    st, warm = L.bounded_wait_search(game, spec, fields, hub, p, bound, fifo, cost,
                                     warm=[cold_st, other], **SEARCH)
    assert seeded[-1] >= 1 and sum(seeded) <= 2             # each seeds one LP at most
    assert [t['d'] for t in warm] == [t['d'] for t in cold]
    for t, u in zip(warm, cold):
        assert (t['lp'] is None) == (u['lp'] is None)
        assert t['lp'] is None or abs(t['lp'] - u['lp']) < VALUE_TOL
    assert check_strategy(game, spec, st, game.init).ok
    assert cost(st) >= st.meta['lp_value'] - VALUE_TOL and st.meta['lp_value'] >= bound - TOL


def test_raised_bounds_grow_only_where_the_optimum_binds():
    """d_i grows by max(1, ceil(growth (d_i - K))) where the mass at the bound is at least
    BIND_FRACTION of the largest, capped at d_max; with no mass at any bound, all grow."""
    K = 2
    new = L.raised_bounds([8, 8, 4], [0.02, 0.001, 0.5], K, 20, 0.5)
    assert new.tolist() == [8, 8, 5]
    assert L.raised_bounds([8, 8, 8], [0.3, 0.1, 0.0], K, 20, 0.5).tolist() == [11, 11, 8]
    assert L.raised_bounds([8, 19, 8], [0.0, 0.0, 0.0], K, 20, 0.5).tolist() == [11, 20, 11]
    assert L.raised_bounds([20, 20, 20], [1.0, 1.0, 1.0], K, 20, 0.5).tolist() == [20, 20, 20]


def test_search_stops_at_the_cap_and_names_the_reason():
    """A d_max that the search reaches before the bound: stop 'cap' with the LP above it;
    a d_max with no realizable bounds at all is an error that names it."""
    hub, game, spec, fields = _hub(MEDIUM)
    fifo = fifo_table(spec, fields)
    p = np.array([0.3, 0.15, 0.15, 0.4])
    bound = L.lp_value(game, spec, fields, hub, L.free_product(game, spec, hub), p)

    def cost(st):
        return performance(game, spec, fields, hub, st, p)['cost']
    cfg = {**SEARCH, 'd_start': 5, 'd_max': 5}
    st, trace = L.bounded_wait_search(game, spec, fields, hub, p, bound, fifo, cost, **cfg)
    assert st.meta['stop'] == 'cap' and [t['d'] for t in trace] == [[5, 5, 5]]
    assert st.meta['lp_value'] > bound * (1 + cfg['tol'])
    with pytest.raises(ValueError, match='up to 4 are realizable'):
        L.bounded_wait_search(game, spec, fields, hub, p, bound, fifo, cost,
                              **{**SEARCH, 'd_start': 4, 'd_max': 4})


def test_multichain_falls_back_to_the_lp(monkeypatch):
    """Where a chain is not unichain the fast path hands over to HiGHS (same value)."""
    hub, game, spec, fields = _hub(SMALL)
    p = np.array([0.3, 0.3, 0.2, 0.2])
    product = L.build_product(game, spec, fields, hub, [4] * 3)
    fast = L.exact_policy(game, spec, fields, hub, product, p)[0]

    def refuse(*_args, **_kwargs):
        raise L.cmdp.MultichainError('test')
    monkeypatch.setattr(L.cmdp, 'solve_minmax', refuse)
    val, policy, _mixed = L.exact_policy(game, spec, fields, hub, product, p)
    assert policy is not None and abs(val - fast) < VALUE_TOL
    assert abs(L.lp_value(game, spec, fields, hub, product, p) - fast) < VALUE_TOL
