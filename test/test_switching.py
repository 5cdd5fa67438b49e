"""θ and τ of §IV-B (rsr_ros.core.switching): edge cases, fallback, bundle form, concrete runs."""
import numpy as np
import pytest

from rsr_ros.core import polytopes as pt
from rsr_ros.core.controller import restart_on_switch, SwitchedController
from rsr_ros.core.switching import (naive_theta, naive_theta_many, Switcher, SwitchState, Tables,
                                    theta, theta_many)
from rsr_ros.core.verify_switching import demo

# 5 states, 2 goals: F1 = {1}, F2 = {2, 3}; W1 = all, W2 = {0, 1, 2}
F = [np.array([0, 1, 0, 0, 0], bool), np.array([0, 0, 1, 1, 0], bool)]
W = [np.ones(5, bool), np.array([1, 1, 1, 0, 0], bool)]
T = Tables(W, F)
T_PAPER = Tables(W, F, reset_on_stay=True)
FULL = 0b11


def test_reset_only_when_V_full():
    # V = {F1} only: region 1 with g' ∈ W_2 does not switch; g's goals are recorded
    assert theta(SwitchState(0b01, 0), (2, 0, 0, 0), 1, T) == SwitchState(0b11, 0)
    # V full, same transition: reset and switch
    assert theta(SwitchState(FULL, 0), (2, 0, 0, 0), 1, T) == SwitchState(0, 1)


def test_W_is_checked_on_g_next():
    # g = 0 ∈ W_2 but g' = 3 ∉ W_2: no switch, V stays full
    assert theta(SwitchState(FULL, 0), (0, 0, 0, 3), 1, T) == SwitchState(FULL, 0)
    # g = 3 ∉ W_2 but g' = 2 ∈ W_2: switch
    assert theta(SwitchState(FULL, 0), (3, 0, 0, 2), 1, T) == SwitchState(0, 1)


def test_visit_update_uses_source_state():
    assert theta(SwitchState(0, 0), (1, 0, 0, 4), None, T) == SwitchState(0b01, 0)   # g ∈ F1
    assert theta(SwitchState(0, 0), (4, 0, 0, 1), None, T) == SwitchState(0, 0)      # g' ∈ F1


def test_region_none_and_own_region():
    assert theta(SwitchState(FULL, 1), (4, 0, 0, 0), None, T) == SwitchState(FULL, 1)
    # own region, the paper's literal reading: resets V (its first bullet has no j ≠ i)
    # without changing i
    assert theta(SwitchState(FULL, 1), (4, 0, 0, 0), 1, T_PAPER) == SwitchState(0, 1)
    # default: V stays full until a real switch, so the next belief can act at once
    assert theta(SwitchState(FULL, 1), (4, 0, 0, 0), 1, T) == SwitchState(FULL, 1)
    assert theta(SwitchState(FULL, 1), (4, 0, 0, 0), 0, T) == SwitchState(0, 0)


def test_vectorised_theta_equals_scalar():
    rng = np.random.default_rng(1)
    for trial in range(6):
        S, N, n = 7, 3, 3
        W_ = [rng.random(S) < 0.6 for _ in range(N)]
        F_ = [rng.random(S) < 0.4 for _ in range(n)]
        tb = Tables(W_, F_, reset_on_stay=bool(trial % 2))
        k = 400
        V, i = rng.integers(0, 1 << n, k), rng.integers(0, N, k)
        V[::3] = tb.full
        g, g2, r = rng.integers(0, S, k), rng.integers(0, S, k), rng.integers(-1, N, k)
        for scalar, many in ((theta, theta_many), (naive_theta, naive_theta_many)):
            Vv, iv = many(tb, V, i, g, g2, r)
            for t in range(k):
                want = scalar(SwitchState(int(V[t]), int(i[t])), (int(g[t]), 0, 0, int(g2[t])),
                              None if r[t] < 0 else int(r[t]), tb)
                if scalar is naive_theta:
                    assert int(iv[t]) == want.active
                else:
                    assert (int(Vv[t]), int(iv[t])) == want


def switcher(W_=W, reset_on_stay=False):
    C = np.array([[1.0, 9.0], [9.0, 1.0]])
    polys = pt.halfspaces(C, C.min(axis=0), 4.0)
    return Switcher(polys, W_, F, C, reset_on_stay=reset_on_stay), C, polys


def test_tau_region_prefers_lowest_index_that_wins_from_g():
    sw, _, _ = switcher()
    p_mid = np.array([0.5, 0.5])                         # in S_1 and S_2 (ε = 4)
    assert sw.region(0, p_mid) == (0, 'region')
    assert sw.region(0, [0.1, 0.9]) == (1, 'region')
    # g = 3 ∉ W_2: τ skips S_2 although p ∈ S_2 only → fallback among winners {ρ1}
    assert sw.region(3, [0.1, 0.9]) == (0, 'fallback')


def test_tau_fallback_is_dominating_winner_when_p_in_no_region():
    C = np.array([[1.0, 9.0], [9.0, 1.0]])
    polys = pt.halfspaces(C, C.min(axis=0), 0.5)          # tiny ε: the middle is uncovered
    sw = Switcher(polys, W, F, C)
    assert not sw.chooser.members(np.array([0.45, 0.55])).any()
    assert sw.region(0, [0.45, 0.55]) == (1, 'fallback')  # C_2·p = 4.6 < C_1·p = 5.4
    assert sw.region(3, [0.45, 0.55]) == (0, 'fallback')  # only ρ1 wins from state 3


def test_no_strategy_wins_keeps_current():
    sw, _, _ = switcher([np.array([1, 1, 1, 1, 0], bool), np.array([1, 1, 1, 0, 0], bool)])
    assert sw.region(4, [0.1, 0.9]) == (None, 'none')
    sw.reset(0, [0.9, 0.1])
    d = sw.step(1, 0, 0, 4, [0.1, 0.9])
    assert d.active == 0 and not d.switched and d.region is None
    assert 'no strategy wins' in d.reason


@pytest.mark.parametrize('paper', [True, False])
def test_reset_and_step_sequence_with_reasons(paper):
    sw, _, _ = switcher(reset_on_stay=paper)
    d = sw.reset(0, [0.9, 0.1])
    assert (d.active, d.switched, d.region, d.visited) == (0, False, 0, frozenset({0, 1}))
    d = sw.step(0, 0, 0, 1, [0.1, 0.9])                  # V full at start: switch at once
    assert (d.active, d.switched, d.visited) == (1, True, frozenset())
    assert 'all 2 goals visited under ρ1' in d.reason and 'switch to ρ2' in d.reason
    d = sw.step(1, 0, 0, 0, [0.9, 0.1])                  # records F1 (g = 1), waits for F2
    assert (d.active, d.switched, d.visited) == (1, False, frozenset({0}))
    assert 'no switch before all are visited' in d.reason and 'τ prefers ρ1' in d.reason
    d = sw.step(0, 0, 0, 2, [0.9, 0.1])
    assert d.visited == frozenset({0}) and not d.switched
    d = sw.step(2, 0, 0, 0, [0.9, 0.1])                  # g = 2 ∈ F2: now V is full
    assert d.visited == frozenset({0, 1}) and d.active == 1
    d = sw.step(0, 0, 0, 0, [0.1, 0.9])                  # own region: keep ρ2
    if paper:                                            # the paper resets V
        assert (d.active, d.switched, d.visited) == (1, False, frozenset())
        assert 'restart visit tracking' in d.reason
    else:                                                # V stays full: τ can act next
        assert (d.active, d.switched, d.visited) == (1, False, frozenset({0, 1}))
        assert 'all goals still count as visited' in d.reason
        d = sw.step(0, 0, 0, 0, [0.9, 0.1])
        assert (d.active, d.switched) == (0, True)


def test_step_agrees_with_pure_theta_and_tau():
    rng = np.random.default_rng(3)
    sw, _, _ = switcher()
    sw.reset(0, [0.5, 0.5])
    for _ in range(300):
        g, g2 = (int(x) for x in rng.integers(0, 5, 2))
        p = rng.dirichlet([1, 1])
        before = sw.state
        region, _ = sw.region(g2, p)
        d = sw.step(g, 0, 0, g2, p)
        assert sw.state == theta(before, (g, 0, 0, g2), region, T)
        assert d.active == sw.state.active and d.switched == (before.active != d.active)


def test_bundle_dict_form_matches_arrays():
    C = np.array([[1.0, 9.0], [9.0, 1.0]])
    ell, eps = C.min(axis=0), 4.0
    polys = pt.halfspaces(C, ell, eps)
    b = {'candidates': [[1, 0], [0, 1]], 'costs': C.tolist(), 'vertex_optimum': ell.tolist(),
         'epsilon': eps, 'polytopes': [{'H': H.tolist(), 'b': bb.tolist()} for H, bb in polys],
         'strategies': [{'winning': np.flatnonzero(w).tolist()} for w in W],
         'game': {'num_states': 5, 'guarantees': [np.flatnonzero(f).tolist() for f in F]}}
    a, s2 = Switcher(polys, W, F, C), Switcher.from_bundle(b)
    rng = np.random.default_rng(4)
    for sw in (a, s2):
        sw.reset(0, [0.5, 0.5])
    for _ in range(200):
        g, g2 = (int(x) for x in rng.integers(0, 5, 2))
        p = rng.dirichlet([1, 1])
        ds = [sw.step(g, 0, 0, g2, p) for sw in (a, s2)]
        assert ds[0] == ds[1]


def test_bundle_without_regions_is_rejected():
    from rsr_ros.errors import BundleError
    with pytest.raises(BundleError, match='polytopes'):
        Switcher.from_bundle({'costs': [[1.0]], 'strategies': [{'winning': [0]}],
                              'game': {'num_states': 1, 'guarantees': [[0]]}})


def run_demo(rule, steps=200):
    """Concrete closed loop on the demo game with p flipping region every step."""
    game, spec, strategies, winning = demo()
    C = np.array([[1.0, 9.0], [9.0, 1.0]])
    sw = Switcher(pt.halfspaces(C, C.min(axis=0), 0.5), winning, spec.guarantees, C)
    ctl = SwitchedController(strategies, sw, game)
    ps = [np.array([0.9, 0.1]), np.array([0.1, 0.9])]
    g, visits = 0, []
    ctl.reset(g, ps[0])
    V = sw.state.visited
    for t in range(steps):
        p = ps[(t + 1) % 2]
        if rule == 'theta':
            g2 = ctl.step(g, 0, p).g_next
        else:       # the naive rule through the controller's vectorised step
            a, m2 = ctl.move_many(ctl.active, ctl.memory, g, 0)
            g2 = int(game.delta[g, 0, a])
            region = sw.region(g2, p)[0]
            V, i, m = ctl.switch_many(V, ctl.active, m2, g, g2,
                                      -1 if region is None else region, rule=naive_theta_many)
            ctl.active, ctl.memory = int(i), int(m)
        g = g2
        visits.append(g)
    return visits


def test_restart_on_switch_is_the_memory_rule():
    """Kept strategy: its next memory; switched: the new strategy's initial memory."""
    init = np.array([0, 3, 5])
    assert restart_on_switch(1, 1, 2, init) == 2
    assert restart_on_switch(1, 2, 2, init) == 5
    out = restart_on_switch(np.array([0, 0, 2]), np.array([0, 1, 1]), np.array([7, 7, 7]), init)
    assert out.tolist() == [7, 3, 3]


def test_concrete_demo_run_theta_visits_both_goals_naive_starves_office():
    v = run_demo('theta')
    assert v[100:].count(1) > 10 and v[100:].count(2) > 10
    assert 2 not in run_demo('naive')
