"""The closed loop's liveness bound is the worst case under the environment assumption (issue 10).

``core.costs.worst_cost`` (a longest path over the support of the environment's inputs),
``ServiceRobot.worst_costs`` and its use in ``split_rounds`` and the in-process engine.
"""
import numpy as np
import pytest

from rsr_ros import domains
from rsr_ros.apps.loop import engine as eng
from rsr_ros.apps.loop import rounds as rounds_mod
from rsr_ros.bundle import format as bundles
from rsr_ros.core import gr1
from rsr_ros.core.costs import expected_cost, worst_cost, worst_vertex_costs
from rsr_ros.core.game import Game, Strategy
from rsr_ros.errors import VerificationError
from rsr_ros.runtime.mission import MissionRuntime

#: Relative tolerance between costs summed in different orders (a play forwards, the longest
#: path backwards).
SUM_TOL = 1e-12
START, A, B, GOAL = range(4)
NAMES = ('start', 'a', 'b', 'goal')


def tiny(back_to_start=False):
    """A four-state game: start -e0/1-> a -5-> goal; start -e1/2-> b, b -e0/1-> goal, b -e1/3-> a.

    One output; with ``back_to_start`` a's input e1 leads back to start (a cycle).
    """
    delta = np.full((4, 2, 1), GOAL)
    delta[START, :, 0] = (A, B)
    delta[B, 1, 0] = A
    if back_to_start:
        delta[A, 1, 0] = START
    cost = np.zeros((4, 2, 1))
    cost[START, :, 0] = (1.0, 2.0)
    cost[A, :, 0] = 5.0
    cost[B, :, 0] = (1.0, 3.0)
    game = Game(delta, np.eye(4, dtype=bool)[START], state_names=NAMES,
                input_names=('e0', 'e1'), output_names=('go',))
    strategy = Strategy.memoryless(np.zeros((4, 2)))
    target = np.eye(4, dtype=bool)[GOAL]
    return game, strategy, cost, target


def probabilities(b, a=(1.0, 0.0)):
    P = np.array([[0.5, 0.5], a, b, [1.0, 0.0]])
    return P


def test_worst_cost_is_the_longest_play_over_the_support():
    game, strategy, cost, target = tiny()
    P = probabilities(b=(0.9, 0.1))
    # plays: 1 + 5 = 6; 2 + 1 = 3; 2 + 3 + 5 = 10 (the unlikely one is the worst)
    assert worst_cost(game, strategy, cost, START, P, target) == 10.0
    assert expected_cost(game, strategy, cost, START, P, target) == pytest.approx(4.85)
    # only the support counts: without b's e1 the 10 s play cannot happen
    assert worst_cost(game, strategy, cost, START, probabilities(b=(1.0, 0.0)), target) == 6.0
    both = worst_vertex_costs(game, strategy, cost, START,
                              [P, probabilities(b=(0.0, 1.0))], target)
    assert both.tolist() == [10.0, 10.0]


def test_worst_cost_follows_the_strategy_memory():
    # memory 1 after a visit to a: the second time at start the strategy takes 'exit'
    game, _, cost, target = tiny(back_to_start=True)
    delta = np.concatenate([game.delta, np.full((4, 2, 1), GOAL)], axis=2)
    game = Game(delta, game.init, state_names=NAMES, input_names=('e0', 'e1'),
                output_names=('go', 'exit'))
    cost = np.concatenate([cost, np.full((4, 2, 1), 7.0)], axis=2)
    action, memory = np.zeros((2, 4, 2)), np.zeros((2, 4, 2))
    action[1, START] = 1
    memory[:, A] = 1
    memory[1] = 1
    strategy = Strategy(action, memory)
    P = probabilities(b=(0.5, 0.5), a=(0.5, 0.5))
    # start -e1- b -e1- a -e1- start (memory 1) -exit- goal: 2 + 3 + 5 + 7
    assert worst_cost(game, strategy, cost, START, P, target) == 17.0


def test_worst_cost_names_a_reachable_cycle():
    game, strategy, cost, target = tiny(back_to_start=True)
    P = probabilities(b=(1.0, 0.0), a=(0.5, 0.5))
    with pytest.raises(VerificationError, match='loop at start'):
        worst_cost(game, strategy, cost, START, P, target)
    # the cycle needs a's e1: without it the target is guaranteed
    assert worst_cost(game, strategy, cost, START, probabilities(b=(1.0, 0.0)), target) == 6.0
    undefined = Strategy.memoryless(np.where(np.arange(4)[:, None] == B, -1, 0)
                                    * np.ones((4, 2)))
    with pytest.raises(VerificationError, match='undefined at b after input e0'):
        worst_cost(game, undefined, cost, START, probabilities(b=(1.0, 0.0)), target)


@pytest.fixture(scope='module')
def robust():
    """(domain, bundle, the bundle's strategies) of the robust service robot (the demo's)."""
    dom = domains.get('service_robot_robust')
    bundle = bundles.load(bundles.default_path(dom.name))
    return dom, bundle, MissionRuntime(bundle, dom).strategies


def test_worst_costs_bound_the_expected_ones_on_the_robust_domain(robust):
    dom, _, strategies = robust
    for strategy in strategies:
        C, W = dom.costs(strategy), dom.worst_costs(strategy)
        assert np.all(W >= C * (1 - SUM_TOL))
        # with the misses the game allows the worst round is longer than the old,
        # expected-cost bound 1.25 · max_j C + 10 s
        old = rounds_mod.LIVENESS_FACTOR * C.max() + rounds_mod.LIVENESS_SLACK_S
        assert W.max() > old


def test_worst_costs_equal_costs_under_perfect_sensing(loaded):
    bundle, dom = loaded
    assert not dom.sensing.max_misses
    rt = MissionRuntime(bundle, dom)
    for strategy in [*rt.strategies, gr1.synthesize(dom.game, dom.spec)]:
        assert dom.worst_costs(strategy) == pytest.approx(dom.costs(strategy), rel=SUM_TOL)


def test_split_rounds_takes_the_liveness_bound_from_worst():
    decisions = [{'time': 0.0, 'active': 0, 'p': None, 'switched': False, 'kind': 'start',
                  'g_next': 0}]
    C, W = [[10.0, 20.0]], [[30.0, 40.0]]
    r, = rounds_mod.split_rounds(decisions, [], [], 0, C, ('R1', 'R4'))
    assert r.liveness_bound == rounds_mod.LIVENESS_FACTOR * 20.0 + rounds_mod.LIVENESS_SLACK_S
    r, = rounds_mod.split_rounds(decisions, [], [], 0, C, ('R1', 'R4'), worst=W)
    assert r.liveness_bound == rounds_mod.LIVENESS_FACTOR * 40.0 + rounds_mod.LIVENESS_SLACK_S


def test_a_round_with_the_misses_the_game_allows_is_no_liveness_violation(robust):
    # seed 28, switching: round 0 is played by rho_2 with the human in R1, whose first two
    # looks miss (the game allows max_misses = 2; the seed's common random numbers
    # u[0, R1, 0..2] = 0.114, 0.089, 0.773): 506 s, over the expected-cost bound
    # 1.25 * max_j C(rho_2, e_j) + 10 s = 321 s that flagged such rounds before issue 10's
    # fix (the case issue 10 found: seed 3's round 2, before the draws were common)
    dom, bundle, strategies = robust
    res = eng.Engine('switching', 28, 1, domain=dom, bundle=bundle).run()
    r = res.rounds[0]
    looks = [seen for t, room, seen in res.observations
             if r.start <= t <= r.found_at and room == r.human]
    assert looks.count(False) == dom.sensing.max_misses and looks[-1]
    old = (rounds_mod.LIVENESS_FACTOR * np.max(bundle.C[r.active])
           + rounds_mod.LIVENESS_SLACK_S)
    assert r.time_to_find > old
    worst = dom.worst_costs(strategies[r.active]).max()
    assert r.liveness_bound == (rounds_mod.LIVENESS_FACTOR * worst
                                + rounds_mod.LIVENESS_SLACK_S)
    assert res.violations.liveness == 0, res.violations.details
    assert not r.assumption_breach and res.violations.assumption_breaches == 0
    assert len(rounds_mod.completed(res.rounds)) == 1


#: ``rsr demo --only compare --seed 2`` before issue 17 (independent miss draws): the fixed
#: policy's round 6, human in R1, bound 1.25 · max_j W + 10 s = 740.6 s.  The looks (t, room,
#: seen) of the run: R4, R8 and R1 cleared (three not-seen looks each), so R1's third miss
#: broke the game's assumption (max_misses = 2); the runtime reset the counts and searched
#: again, and found the human at 2887.82 s, 948.1 s after the round start.
SEED2_ROUND6 = (1939.68, 2887.82, [
    (1958.84, 'R4'), (1979.9, 'R4'), (2029.14, 'R4'), (2094.42, 'R8'), (2166.44, 'R8'),
    (2238.48, 'R8'), (2313.22, 'R1'), (2389.84, 'R1'), (2466.18, 'R1'), (2525.66, 'R4'),
    (2591.0, 'R8'), (2663.16, 'R8'), (2735.22, 'R8'), (2801.0, 'R4'), (2822.08, 'R4')])
SEED2_WORST = (740.6075400626085 - rounds_mod.LIVENESS_SLACK_S) / rounds_mod.LIVENESS_FACTOR


def one_round(start, found, misses, human='R1', labels=('R1', 'R4', 'R8')):
    """split_rounds' inputs for round 1 from ``start`` whose not-seen looks are ``misses``
    [(t, room)] and which sees the human at ``found``; W = SEED2_WORST for every room."""
    decisions = [{'time': 0.0, 'active': 0, 'p': None, 'switched': False, 'kind': 'start',
                  'g_next': 0},
                 {'time': start, 'active': 0, 'p': None, 'switched': False, 'kind': 'step',
                  'g_next': 0}]
    obs = [(100.0, human, True)]       # round 0 finds the human in 100 s
    obs += [(t, room, False) for t, room in misses] + [(found, human, True)]
    C = [[300.0, 100.0, 150.0]]
    W = [[SEED2_WORST] * len(labels)]
    return decisions, obs, [(0.0, human)], C, W, labels


def test_seed2_round6_broke_the_assumption_and_is_counted_apart():
    start, found, misses = SEED2_ROUND6
    decisions, obs, truths, C, W, labels = one_round(start, found, misses)
    rounds = rounds_mod.split_rounds(decisions, obs, truths, 0, C, labels, worst=W,
                                     max_misses=2)
    r = rounds[1]
    assert r.time_to_find == pytest.approx(948.14) and r.liveness_bound == pytest.approx(740.6,
                                                                                         abs=0.01)
    assert r.misses == 3 and r.assumption_breach
    v = rounds_mod.violations(rounds, [], [], lambda xy: 'R1', found)
    assert v.liveness == 0 and v.total == 0
    assert v.assumption_breaches == 1 and 'round 1' in v.breach_details[0]
    # without the miss model (or before the fix) it was a liveness violation
    v = rounds_mod.violations(rounds_mod.split_rounds(decisions, obs, truths, 0, C, labels,
                                                      worst=W), [], [], lambda xy: 'R1', found)
    assert v.liveness == 1 and v.assumption_breaches == 0


def test_a_long_round_within_the_assumption_is_a_violation():
    # the same long round with R1 missed only twice (R4 and R8 as often): no breach, so the
    # guarantee is broken and it counts
    start, found, misses = SEED2_ROUND6
    kept = [(t, room) for t, room in misses if room != 'R1'][:6] + \
        [(t, room) for t, room in misses if room == 'R1'][:2]
    decisions, obs, truths, C, W, labels = one_round(start, found, sorted(kept))
    rounds = rounds_mod.split_rounds(decisions, obs, truths, 0, C, labels, worst=W,
                                     max_misses=2)
    assert rounds[1].misses == 2 and not rounds[1].assumption_breach
    v = rounds_mod.violations(rounds, [], [], lambda xy: 'R1', found)
    assert v.liveness == 1 and v.assumption_breaches == 0 and v.total == 1
