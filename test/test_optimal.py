"""Cost-optimal synthesis: a hand-solved toy game, and C*(p) for the robot vs brute force."""
import itertools
import math

from conftest import edge_levels, packaged_config
import numpy as np
import pytest

from rsr_ros.core.check import check_strategy
from rsr_ros.core.game import Game, GR1, NO_ACTION
from rsr_ros.core.gr1 import winning_region
from rsr_ros.core.optimal import optimal_strategy

#: Brute-force and synthesized optima agree to this relative tolerance (seconds).
OPT_TOL = 1e-9
#: Σ_j q_j C(ρ, e_j) (executed) vs the optimiser's value at the round start (Assumption 2).
ASSUMPTION2_TOL = 1e-9


def toy():
    """0 → {5 (cheap, but 6 ∈ F leads to the trap 2), 4 (branch)}; 4 → 1 ∈ F directly or via 3.

    Optimal inside the winning region {0, 1, 3, 4}: V(3) = 1, V(4) = 2, V(0) = 3, V(1) = 4.
    """
    S, E, A = 7, 2, 2
    delta = np.repeat(np.arange(S), E * A).reshape(S, E, A)
    cost = np.zeros((S, E, A))
    sys_safe = np.zeros((S, E, A), dtype=bool)
    env_safe = np.zeros((S, E), dtype=bool)
    env_safe[:, 0] = True
    env_safe[4, 1] = True

    def edge(s, e, a, t, c):
        delta[s, e, a], cost[s, e, a], sys_safe[s, e, a] = t, c, True
    edge(0, 0, 0, 5, 1.0)
    edge(0, 0, 1, 4, 1.0)
    edge(5, 0, 0, 6, 0.5)
    edge(5, 0, 1, 6, 0.5)
    edge(6, 0, 0, 2, 1.0)               # 2 is a trap: no legal output
    edge(1, 0, 0, 0, 1.0)
    edge(1, 0, 1, 0, 3.0)
    edge(3, 0, 0, 1, 1.0)               # tie: lowest output wins
    edge(3, 0, 1, 1, 1.0)
    edge(4, 0, 0, 1, 2.0)
    edge(4, 0, 1, 3, 3.0)
    edge(4, 1, 0, 1, 10.0)
    edge(4, 1, 1, 3, 1.0)
    F = np.zeros(S, dtype=bool)
    F[[1, 6]] = True
    init = np.zeros(S, dtype=bool)
    init[0] = True
    game = Game(delta, init)
    spec = GR1(env_safe=env_safe, sys_safe=sys_safe, guarantees=(F,))
    return game, spec, cost, F


@pytest.mark.parametrize('p4', [0.5, 1.0])
def test_toy_game_hand_solved(p4):
    game, spec, cost, F = toy()
    win = winning_region(game, spec)
    assert np.flatnonzero(win).tolist() == [0, 1, 3, 4]
    P = spec.env_safe.astype(float)
    P[4] = (p4, 1 - p4)
    strategy, V = optimal_strategy(game, spec, win, cost, P, F)
    assert V[[0, 1, 3, 4]] == pytest.approx([3.0, 4.0, 1.0, 2.0])
    assert np.isinf(V[[2, 5, 6]]).all()
    act = strategy.action[0]
    assert act[0, 0] == 1                      # avoids the cheaper way out of the region
    assert act[3, 0] == 0                      # tie → lowest output
    assert (act[4, 0], act[4, 1]) == (0, 1)    # defined even where P(input) = 0
    assert (act[[2, 5, 6]] == NO_ACTION).all()
    assert check_strategy(game, spec, strategy, win).ok


def test_toy_game_rejects_bad_inputs():
    game, spec, cost, F = toy()
    win = winning_region(game, spec)
    P = spec.env_safe.astype(float)
    P[4] = (0.5, 0.5)
    with pytest.raises(ValueError, match='disallowed'):
        bad = P.copy()
        bad[0, 1] = 0.5
        optimal_strategy(game, spec, win, cost, bad, F)
    with pytest.raises(ValueError, match='not a winning region'):
        wider = win.copy()
        wider[5] = True
        optimal_strategy(game, spec, wider, cost, P, F)


# -- the service robot vs an independent brute force over visiting orders ----------------
def brute_force(robot):
    """T[order][j]: time to find the human in room j when visiting rooms in ``order``.

    Derived from the floor plan's shortest paths and the config's battery model only.  Per
    order the robot drives dock → room → dock and, before each later room, charges the
    fewest charge actions that leave enough for that room and back (battery > 0 on
    arrival).  Charging later never costs more than charging earlier (every earlier
    second delays every later room too, and k+1 actions now save at most one later), so
    this greedy rule is the optimal charging for the order.
    """
    cfg = packaged_config()
    bat, v, fp = cfg['battery'], cfg['robot']['nav_speed'], robot.floorplan
    B = round(bat['capacity'] / bat['resolution'])
    per_charge = math.floor(bat['charge_step'] * bat['charge_per_second'] / bat['resolution'])

    def trip(i, j):
        path = fp.path(i, j)
        edges = list(zip(path, path[1:]))
        return (sum(fp.edge_length(a, b) for a, b in edges) / v,
                sum(edge_levels(cfg, fp.edge_length(a, b)) for a, b in edges))
    dock = fp.node('dock')
    rooms = list(range(len(robot.labels)))
    look = [fp.node(f'{r}_look') for r in robot.labels]
    table = {}
    for order in itertools.permutations(rooms):
        T, level, now = np.zeros(len(rooms)), B, 0.0
        for r in order:
            (t_out, l_out), (t_back, l_back) = trip(dock, look[r]), trip(look[r], dock)
            need = l_out + l_back + 1
            k = max(0, math.ceil((need - level) / per_charge))
            now += k * bat['charge_step']
            level = min(level + k * per_charge, B)
            now += t_out
            T[r] = now
            now += t_back
            level -= l_out + l_back
        table[order] = T
    return table


def sample_points(n_random=16, seed=7):
    rng = np.random.default_rng(seed)
    pts = [np.eye(3)[j] for j in range(3)]                                 # vertices
    pts += [np.array(x) for x in ([0.5, 0.5, 0], [0, 0.3, 0.7], [0.9, 0, 0.1])]   # edges
    pts += [np.array([1, 1, 1]) / 3]
    pts += list(rng.dirichlet(np.ones(3), size=n_random))
    return pts


def test_optimum_matches_brute_force(robot):
    table = brute_force(robot)
    pts = sample_points()
    assert len(pts) >= 20
    for p in pts:
        best = min(float(T @ p) for T in table.values())
        strategy = robot.synthesize(p)
        value = strategy.meta['value']
        assert value == pytest.approx(best, rel=OPT_TOL), p
        assert robot.optimum(p) == pytest.approx(best, rel=OPT_TOL)
        order = tuple(robot.labels.index(r) for r in robot.visit_order(strategy))
        executed = robot.costs(strategy)
        assert executed == pytest.approx(table[order], rel=OPT_TOL)
        # Assumption 2: the executed plays average to the optimiser's value
        assert float(executed @ p) == pytest.approx(value, rel=ASSUMPTION2_TOL)
        result = check_strategy(robot.game, robot.spec, strategy, robot.win)
        assert result.ok, result.message


def test_boundary_strategies_find_the_human_everywhere(robot):
    for p in sample_points(n_random=0):
        c = robot.optimal_costs(p)
        assert np.isfinite(c).all() and (c > 0).all()
        assert sorted(robot.visit_order(robot.synthesize(p))) == sorted(robot.labels)
    assert robot.vertex_optimum() == pytest.approx(
        [min(T[j] for T in brute_force(robot).values()) for j in range(3)], rel=OPT_TOL)


def test_candidate_strategies_visit_in_likelihood_order(robot):
    orders = [robot.visit_order(robot.synthesize(p)) for p in robot.candidates]
    assert [o[0] for o in orders] == ['R1', 'R4', 'R8']


def _plain_sweep(S, E, win, target, succ, c, starts, p_state, prob, live, V):
    """The Bellman sweep in its plain form (segment minima, then contributions summed in
    node order): what ``_Sweep`` must reproduce float for float."""
    U = np.minimum.reduceat(c + np.where(target[succ], 0.0, V[succ]), starts)
    contrib = np.where(live, prob * np.where(live, U, 0.0), 0.0)
    V_new = np.full(S, np.inf)
    V_new[win] = 0.0
    np.add.at(V_new, p_state, contrib)
    return V_new


@pytest.mark.parametrize('game_of', ['toy', 'robust'])
def test_sweep_is_the_plain_bellman_sweep_bit_for_bit(game_of):
    """The laid-out sweep gives the plain sweep's floats exactly, from random values (∞
    included) and with inputs of probability 0, and so does its frontier form (only where
    the last sweep changed V), so value iteration's fixed point, its sweep count and the
    strategy do not change."""
    from rsr_ros import domains
    from rsr_ros.core.optimal import _legal_triples, _Sweep
    if game_of == 'toy':
        game, spec, cost, F = toy()
        win = winning_region(game, spec)
        probs = [np.where(spec.env_safe, 1.0 / spec.env_safe.sum(axis=1, keepdims=True), 0.0),
                 np.where(spec.env_safe, [1.0, 0.0], 0.0)]
    else:
        domain = domains.get('service_robot_robust')
        game, spec, cost, F, win = domain.game, domain.spec, domain.cost, domain.found, \
            domain.win
        probs = [domain.env_probabilities(np.array(p)) for p in ([0.5, 0.3, 0.2], [1, 0, 0])]
    S, E, _ = game.delta.shape
    s_i, e_i, a_i = _legal_triples(game, spec, win)
    succ = game.delta[s_i, e_i, a_i].astype(np.int64)
    c = cost[s_i, e_i, a_i]
    pair = s_i.astype(np.int64) * E + e_i
    starts = np.flatnonzero(np.r_[True, pair[1:] != pair[:-1]])
    p_state, p_input = pair[starts] // E, pair[starts] % E
    rng = np.random.default_rng(3)
    assert not (probs[-1][p_state, p_input] > 0).all()     # the dead inputs' branch runs
    for env_prob in probs:
        prob = env_prob[p_state, p_input]
        live = prob > 0
        sweep = _Sweep(S, E, win, F, succ, c, starts, p_state, p_input, prob, live)
        for _ in range(4):
            V = np.where(rng.random(S) < 0.2, np.inf, rng.random(S) * 100.0)
            V[~win] = np.inf
            want = _plain_sweep(S, E, win, F, succ, c, starts, p_state, prob, live, V)
            assert sweep(V).tobytes() == want.tobytes()
        # the frontier form: each sweep from the last one's output, given where that output
        # differs from its input, gives the plain sweep's floats, from random values and
        # from value iteration's start (∞, the shapes of frontier it really meets)
        for V in (np.where(rng.random(S) < 0.2, np.inf, rng.random(S) * 100.0),
                  np.where(win & ~spec.env_safe.any(axis=1), 0.0, np.inf)):
            V[~win] = np.inf
            out = sweep(V)
            sizes = []
            for _ in range(12):
                changed = np.flatnonzero(out != V)
                sizes.append(changed.size)
                V, want = out, _plain_sweep(S, E, win, F, succ, c, starts, p_state, prob,
                                            live, out)
                out = sweep.update(V, changed)
                assert out.tobytes() == want.tobytes()
            assert any(0 < n < win.sum() for n in sizes)    # a frontier, not all of S
