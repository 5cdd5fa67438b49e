"""Closed-loop checker on hand-built graphs, lasso validity, strategy loops."""
import numpy as np

from rsr_ros.core.check import check_loop, check_strategy, format_lasso, Lasso, strategy_loop
from rsr_ros.core.game import Game, GR1, NO_ACTION, Strategy
from rsr_ros.core.gr1 import synthesize


def _spec(N, goals, assumptions=(), names=()):
    return GR1(env_safe=np.ones((N, 1), bool), sys_safe=np.ones((N, 1, 1), bool),
               assumptions=tuple(np.isin(np.arange(N), a) for a in assumptions),
               guarantees=tuple(np.isin(np.arange(N), g) for g in goals), guarantee_names=names)


def _run(spec, N, edges, bad=(), init=(0,)):
    src, dst = (np.array(x, dtype=int) for x in zip(*edges)) if edges else (np.zeros(0, int),) * 2
    return check_loop(spec, np.arange(N), src, dst, np.isin(np.arange(N), bad),
                      np.isin(np.arange(N), init)), set(edges)


def _valid_lasso(lasso, edges, start):
    play = lasso.prefix + lasso.cycle
    assert play[0] == start
    assert all((u, v) in edges for u, v in zip(play, play[1:]))
    if lasso.cycle:
        assert (lasso.cycle[-1], lasso.cycle[0]) in edges


def test_bad_node_reachable():
    res, edges = _run(_spec(4, [[0, 3]]), 4, [(0, 1), (1, 2), (3, 3)], bad=[2])
    assert not res.ok and res.good.tolist() == [False, False, False, True]
    assert res.counterexample == Lasso(prefix=[0, 1, 2], cycle=[])
    assert 'no legal output' in res.message


def test_fair_cycle_violating_guarantee():
    spec = _spec(4, [[0]], assumptions=[[2]], names=('find_human',))
    res, edges = _run(spec, 4, [(0, 1), (1, 2), (2, 1), (1, 3)])
    assert not res.ok and 'find_human' in res.message
    lasso = res.counterexample
    _valid_lasso(lasso, edges, 0)
    assert sorted(lasso.cycle) == [1, 2]
    assert res.good.tolist() == [False, False, False, True]


def test_unfair_cycle_is_not_a_violation():
    res, _ = _run(_spec(4, [[0]], assumptions=[[3]]), 4, [(0, 1), (1, 2), (2, 1), (1, 3)])
    assert res.ok and res.good.all() and res.counterexample is None


def test_m0_self_loop_and_dead_end():
    res, edges = _run(_spec(3, [[1]]), 3, [(0, 0), (0, 1), (1, 2)])
    assert not res.ok
    assert res.counterexample == Lasso(prefix=[], cycle=[0])
    assert res.good.tolist() == [False, True, True]           # 1 -> 2 dead end: a finite play
    res, _ = _run(_spec(3, [[1]]), 3, [(0, 1), (1, 2)])
    assert res.ok


def test_two_assumptions_cycle_must_visit_both():
    edges = [(0, 1), (1, 2), (2, 1), (2, 3), (3, 4), (4, 3)]
    # loop {1,2} visits E0 only, loop {3,4} visits E0 (3) and E1 (4): only the latter is fair
    res, e = _run(_spec(5, [[0]], assumptions=[[1, 3], [4]]), 5, edges)
    assert not res.ok
    _valid_lasso(res.counterexample, e, 0)
    assert {3, 4} <= set(res.counterexample.cycle)
    res, _ = _run(_spec(5, [[0]], assumptions=[[1, 3], [0]]), 5, edges)
    assert res.ok


def test_guarantee_visited_on_cycle_ok_second_guarantee_fails():
    edges = [(0, 1), (1, 0)]
    res, _ = _run(_spec(3, [[0], [1]], names=('g0', 'g1')), 3, edges)
    assert res.ok
    res, _ = _run(_spec(3, [[0], [2]], names=('g0', 'g1')), 3, edges)
    assert not res.ok and 'g1' in res.message and 'g0' not in res.message


def test_random_graphs_lassos_are_valid_counterexamples():
    rng = np.random.default_rng(5)
    failures = 0
    for _ in range(200):
        N = int(rng.integers(1, 15))
        k = int(rng.integers(0, 3 * N))
        src, dst = rng.integers(0, N, k), rng.integers(0, N, k)
        m, n = int(rng.integers(0, 3)), int(rng.integers(1, 3))
        spec = GR1(env_safe=np.ones((N, 1), bool), sys_safe=np.ones((N, 1, 1), bool),
                   assumptions=tuple(rng.random(N) < 0.5 for _ in range(m)),
                   guarantees=tuple(rng.random(N) < 0.3 for _ in range(n)))
        bad = rng.random(N) < 0.05
        init = rng.random(N) < 0.5
        res = check_loop(spec, np.arange(N), src, dst, bad, init)
        assert res.ok == (not (init & ~res.good).any())
        if res.ok:
            continue
        failures += 1
        lasso, edges = res.counterexample, set(zip(src.tolist(), dst.tolist()))
        play = lasso.prefix + lasso.cycle
        assert init[play[0]] and not res.good[play].any()
        _valid_lasso(lasso, edges, play[0])
        if not lasso.cycle:
            assert bad[lasso.prefix[-1]]
        else:
            cyc = np.array(lasso.cycle)
            assert any(not F[cyc].any() for F in spec.guarantees)
            assert all(E[cyc].any() for E in spec.assumptions)
        # a node from which a bad node or fair violating cycle is reachable is never good
        assert not res.good[bad].any()
    assert failures >= 50


def _hub_game():
    delta = np.array([[[1, 2]], [[0, 0]], [[0, 0]]])
    game = Game(delta=delta, init=np.array([1, 0, 0], bool), state_names=('hub', 'left', 'right'))
    spec = GR1(env_safe=np.ones((3, 1), bool), sys_safe=np.ones((3, 1, 2), bool),
               guarantees=(np.array([0, 1, 0], bool), np.array([0, 0, 1], bool)),
               guarantee_names=('visit_left', 'visit_right'))
    return game, spec


def test_strategy_loop_and_check_strategy_counterexample_names_states():
    game, spec = _hub_game()
    strat = synthesize(game, spec)
    node_state, src, dst, bad, node_memory = strategy_loop(game, spec, strat)
    assert node_state.tolist() == [0, 1, 2] * 2 and node_memory.tolist() == [0] * 3 + [1] * 3
    assert not bad.any() and len(src) == 6
    assert check_strategy(game, spec, strat, game.init).ok
    always_left = Strategy.memoryless(np.zeros((3, 1), np.int32))
    res = check_strategy(game, spec, always_left, game.init)
    assert not res.ok and 'visit_right' in res.message and 'hub' in res.message
    assert format_lasso(game, node_state[:3], res.counterexample) in (
        '(hub -> left)^ω', '(left -> hub)^ω', 'hub -> (left -> hub)^ω')
    broken = Strategy(action=strat.action.copy(), memory=strat.memory.copy())
    broken.action[0, 0, 0] = NO_ACTION
    res = check_strategy(game, spec, broken, game.init)
    assert not res.ok and res.counterexample.cycle == []
    assert format_lasso(game, np.tile(np.arange(3), 2), res.counterexample) == \
        'hub (no legal output)'


def test_good_equals_solver_on_env_only_game():
    """A loop graph is a game where the environment picks the edge: good == the solver's Z."""
    from rsr_ros.core.gr1 import winning_region
    rng = np.random.default_rng(9)
    for _ in range(150):
        N = int(rng.integers(1, 12))
        k = int(rng.integers(0, 3 * N))
        src, dst = rng.integers(0, N, k), rng.integers(0, N, k)
        bad = rng.random(N) < 0.1
        succ = [sorted(set(dst[src == u].tolist())) or ([u] if bad[u] else []) for u in range(N)]
        D = max(1, max(len(s) for s in succ))
        delta = np.array([[[s[e] if e < len(s) else 0] for e in range(D)] for s in succ])
        env_safe = np.array([[e < len(s) for e in range(D)] for s in succ])
        spec = GR1(env_safe=env_safe, sys_safe=np.broadcast_to(~bad[:, None, None], (N, D, 1)),
                   assumptions=tuple(rng.random(N) < 0.5 for _ in range(int(rng.integers(0, 3)))),
                   guarantees=tuple(rng.random(N) < 0.3 for _ in range(int(rng.integers(1, 3)))))
        res = check_loop(spec, np.arange(N), src, dst, bad, np.ones(N, bool))
        game = Game(delta=delta, init=np.zeros(N, bool))
        assert np.array_equal(res.good, winning_region(game, spec))
