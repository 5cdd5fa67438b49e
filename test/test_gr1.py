"""GR(1) solver: random games against the independent checker, brute force, hand-made games."""
import itertools

import numpy as np
import pytest

from rsr_ros.core.check import check_strategy, strategy_region
from rsr_ros.core.game import Game, GR1, NO_ACTION, play, Strategy
from rsr_ros.core.gr1 import attractor, cpre, Predecessor, solve, synthesize, winning_region
from rsr_ros.errors import Unrealizable


def random_game(rng, S, E, A, m, n, env_density=0.8, sys_density=0.6, goal_density=0.3):
    game = Game(delta=rng.integers(0, S, (S, E, A)), init=rng.random(S) < 0.3)
    spec = GR1(env_safe=rng.random((S, E)) < env_density,
               sys_safe=rng.random((S, E, A)) < sys_density,
               assumptions=tuple(rng.random(S) < 0.4 for _ in range(m)),
               guarantees=tuple(rng.random(S) < goal_density for _ in range(n)))
    return game, spec


def test_random_games_solver_equals_checker():
    """Region of the extracted strategy (by SCC check) == Z, and the strategy wins on Z."""
    rng = np.random.default_rng(20240601)
    kinds = {'all': 0, 'none': 0, 'some': 0}
    for _ in range(400):
        S = int(rng.integers(1, 16))
        game, spec = random_game(rng, S, int(rng.integers(1, 4)), int(rng.integers(1, 4)),
                                 int(rng.integers(0, 3)), int(rng.integers(1, 4)),
                                 env_density=rng.uniform(0.5, 1.0),
                                 sys_density=rng.uniform(0.3, 0.9),
                                 goal_density=rng.uniform(0.1, 0.5))
        sol = solve(game, spec)
        Z = sol.win
        strat = synthesize(game, spec, require_init=False, solution=sol)
        assert strat.num_memory == spec.n
        defined = (strat.action != NO_ACTION)
        needed = Z[None, :, None] & spec.env_safe[None]
        assert (defined >= needed).all(), 'strategy undefined on (j, s, e) with s in Z'
        assert np.array_equal(strategy_region(game, spec, strat), Z)
        res = check_strategy(game, spec, strat, Z)
        assert res.ok, res.message
        kinds['all' if Z.all() else 'none' if not Z.any() else 'some'] += 1
    assert min(kinds.values()) >= 30, kinds      # the sample covers every kind of game


def _product_with_counter(game, spec):
    """Degeneralise ⋀_j GF F_j into one GF F' with a deterministic goal counter in the state."""
    S, E, A = game.delta.shape
    n = spec.n
    F = np.stack(spec.guarantees)                               # [n, S]
    k = np.arange(n)
    k_next = np.where(F, (k[:, None] + 1) % n, k[:, None])      # [n, S]
    delta = np.empty((n * S, E, A), dtype=np.int64)
    for kk in range(n):
        delta[kk * S:(kk + 1) * S] = k_next[kk][:, None, None] * S + game.delta
    pgame = Game(delta=delta, init=np.zeros(n * S, dtype=bool))
    goal = np.zeros(n * S, dtype=bool)
    goal[(n - 1) * S:] = F[n - 1]
    pspec = GR1(env_safe=np.tile(spec.env_safe, (n, 1)),
                sys_safe=np.tile(spec.sys_safe, (n, 1, 1)),
                assumptions=tuple(np.tile(x, n) for x in spec.assumptions), guarantees=(goal,))
    return pgame, pspec


def _memoryless_union(game, spec, limit):
    """Union of the regions of all memoryless strategies (None if there are too many)."""
    S, E, _ = game.delta.shape
    pairs = [(s, e) for s in range(S) for e in range(E) if spec.env_safe[s, e]]
    options = [np.flatnonzero(spec.sys_safe[s, e]).tolist() or [NO_ACTION] for s, e in pairs]
    if np.prod([len(o) for o in options], dtype=float) > limit:
        return None
    union = np.zeros(S, dtype=bool)
    for choice in itertools.product(*options):
        table = np.full((S, E), NO_ACTION, dtype=np.int32)
        for (s, e), a in zip(pairs, choice):
            table[s, e] = a
        union |= strategy_region(game, spec, Strategy.memoryless(table))
    return union


def test_bruteforce_memoryless_n1():
    """With n = 1 the agent's objective is Rabin for the agent: memoryless strategies suffice."""
    rng = np.random.default_rng(7)
    checked = 0
    while checked < 80:
        game, spec = random_game(rng, int(rng.integers(2, 5)), int(rng.integers(1, 3)), 2,
                                 int(rng.integers(0, 3)), 1, sys_density=0.7)
        union = _memoryless_union(game, spec, limit=256)
        if union is None:
            continue
        assert np.array_equal(union, winning_region(game, spec))
        checked += 1


def test_bruteforce_counter_product_n2():
    """For n ≥ 2, memoryless strategies on the goal-counter product decide the original game."""
    rng = np.random.default_rng(11)
    checked = 0
    while checked < 40:
        S = int(rng.integers(2, 4))
        game, spec = random_game(rng, S, int(rng.integers(1, 3)), 2, int(rng.integers(0, 2)),
                                 int(rng.integers(2, 4)), sys_density=0.7, goal_density=0.4)
        pgame, pspec = _product_with_counter(game, spec)
        union = _memoryless_union(pgame, pspec, limit=512)
        if union is None:
            continue
        assert np.array_equal(union[:S], winning_region(game, spec))
        checked += 1


def _spec(game, goals, assumptions=(), env_safe=None, sys_safe=None):
    S, E, A = game.delta.shape
    return GR1(env_safe=np.ones((S, E), bool) if env_safe is None else env_safe,
               sys_safe=np.ones((S, E, A), bool) if sys_safe is None else sys_safe,
               assumptions=tuple(np.isin(np.arange(S), a) for a in assumptions),
               guarantees=tuple(np.isin(np.arange(S), g) for g in goals))


def test_reachability_m0():
    # 0 -a0-> 1 -a0-> 2 (goal, self-loop); a1 always falls into trap 3
    delta = np.array([[[1, 3]], [[2, 3]], [[2, 2]], [[3, 3]]])
    game = Game(delta=delta, init=np.array([1, 0, 0, 0], bool))
    spec = _spec(game, goals=[[2]])
    assert winning_region(game, spec).tolist() == [True, True, True, False]
    strat = synthesize(game, spec)
    assert strat.action[0, :3, 0].tolist() == [0, 0, 0]     # lowest index on ties at 2
    steps = list(play(game, strat, 0, lambda s, t: 0, 5))
    assert [s for s, *_ in steps] == [0, 1, 2, 2, 2]


def test_env_fairness_needed():
    # 0 idle: env stays (e0) or requests (e1); 1 requested: a0 serves (-> 2), a1 ignores; 2 -> 0
    delta = np.array([[[0, 0], [1, 1]], [[2, 0], [2, 0]], [[0, 0], [0, 0]]])
    game = Game(delta=delta, init=np.array([1, 0, 0], bool))
    assert not winning_region(game, _spec(game, goals=[[2]])).any()
    spec = _spec(game, goals=[[2]], assumptions=[[1]])
    assert winning_region(game, spec).all()
    strat = synthesize(game, spec)
    assert strat.action[0, 1].tolist() == [0, 0]
    assert check_strategy(game, spec, strat, np.ones(3, bool)).ok


def test_two_goals_need_counter():
    # hub 0: a0 -> left 1, a1 -> right 2; both return to the hub
    delta = np.array([[[1, 2]], [[0, 0]], [[0, 0]]])
    game = Game(delta=delta, init=np.array([1, 0, 0], bool))
    spec = _spec(game, goals=[[1], [2]])
    assert winning_region(game, spec).all()
    strat = synthesize(game, spec)
    visited = [s2 for *_, s2 in play(game, strat, 0, lambda s, t: 0, 8)]
    assert {1, 2} <= set(visited[-4:])
    for a in (0, 1):                                   # no memoryless strategy wins from the hub
        table = np.zeros((3, 1), np.int32)
        table[0, 0] = a
        assert not strategy_region(game, spec, Strategy.memoryless(table))[0]


def test_unrealizable_names_initial_state():
    # start: env chooses to go to pit (no goal, self-loop) or to goal
    delta = np.array([[[1], [2]], [[1], [1]], [[2], [2]]])
    game = Game(delta=delta, init=np.array([1, 0, 0], bool), state_names=('start', 'pit', 'goal'))
    spec = _spec(game, goals=[[2]])
    with pytest.raises(Unrealizable, match='start'):
        synthesize(game, spec)
    strat = synthesize(game, spec, require_init=False)
    assert (strat.action[0, 2] == 0).all() and (strat.action[0, :2] == NO_ACTION).all()


def test_env_deadlock_won_by_agent_and_sys_deadlock_lost():
    # 0 -> 1 (env has no allowed input: agent wins); 2 -> 3 (agent has no allowed output)
    delta = np.array([[[1]], [[1]], [[3]], [[3]]])
    game = Game(delta=delta, init=np.array([1, 0, 1, 0], bool))
    env_safe = np.array([[True], [False], [True], [True]])
    sys_safe = np.array([[[True]], [[True]], [[True]], [[False]]])
    spec = _spec(game, goals=[[]], env_safe=env_safe, sys_safe=sys_safe)
    assert winning_region(game, spec).tolist() == [True, True, False, False]
    assert cpre(game, spec, np.zeros(4, bool)).tolist() == [False, True, False, False]


def test_attractor_within_and_cpre():
    delta = np.array([[[1, 0]], [[2, 1]], [[2, 2]], [[0, 0]]])
    game = Game(delta=delta, init=np.zeros(4, bool))
    spec = _spec(game, goals=[[2]])
    target = np.array([0, 0, 1, 0], bool)
    assert attractor(game, spec, target).tolist() == [True, True, True, True]
    assert attractor(game, spec, target, within=np.array([1, 0, 1, 1], bool)).tolist() == \
        [False, False, True, False]
    assert cpre(game, spec, target).tolist() == [False, True, True, False]


def test_m0_equals_trivial_assumption_and_determinism():
    rng = np.random.default_rng(3)
    for _ in range(50):
        game, spec = random_game(rng, int(rng.integers(1, 12)), 2, 2, 0, int(rng.integers(1, 3)))
        trivial = GR1(env_safe=spec.env_safe, sys_safe=spec.sys_safe,
                      assumptions=(np.ones(game.num_states, bool),), guarantees=spec.guarantees)
        assert np.array_equal(winning_region(game, spec), winning_region(game, trivial))
        a, b = synthesize(game, spec, False), synthesize(game, spec, False)
        assert np.array_equal(a.action, b.action) and np.array_equal(a.memory, b.memory)


def test_validate_shapes():
    game = Game(delta=np.zeros((2, 1, 1), int), init=np.zeros(2, bool))
    spec = GR1(env_safe=np.ones((3, 1), bool), sys_safe=np.ones((2, 1, 1), bool),
               guarantees=(np.ones(2, bool),))
    with pytest.raises(ValueError, match='env_safe'):
        solve(game, spec)


def test_predecessor_equals_cpre():
    """The fixpoint's laid-out Cpre gives cpre's sets: random games (inputs with no legal
    output, states with no allowed input included) and the robust service robot's game."""
    from rsr_ros import domains
    rng = np.random.default_rng(11)
    cases = [random_game(rng, int(rng.integers(1, 16)), int(rng.integers(1, 4)),
                         int(rng.integers(1, 4)), 0, 1, env_density=rng.uniform(0.0, 1.0),
                         sys_density=rng.uniform(0.0, 1.0)) for _ in range(200)]
    robot = domains.get('service_robot_robust')
    cases.append((robot.game, robot.spec))
    for game, spec in cases:
        pre = Predecessor(game, spec)
        for density in (0.0, 0.3, 0.9, 1.0):
            X = rng.random(game.num_states) < density
            assert np.array_equal(pre(X), cpre(game, spec, X))
