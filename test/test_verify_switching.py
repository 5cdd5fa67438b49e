"""Verified switching: game × strategies × θ model-checked (rsr_ros.core.verify_switching)."""
import numpy as np

from rsr_ros.core import gr1
from rsr_ros.core.check import strategy_region
from rsr_ros.core.game import Game, GR1, NO_ACTION, Strategy
from rsr_ros.core.switching import naive_theta, SwitchState, Tables
from rsr_ros.core.verify_switching import (demo, demo_contrast, describe_lasso, missed_goals,
                                           switched_loop)


def lasso_is_a_path(loop, lasso):
    """Consecutive lasso nodes are product edges, the cycle closes, it starts initial."""
    edges = set(zip(loop.src.tolist(), loop.dst.tolist()))
    seq = lasso.prefix + lasso.cycle
    assert loop.init[seq[0]]
    assert all((u, v) in edges for u, v in zip(seq, seq[1:]))
    if lasso.cycle:
        assert (lasso.cycle[-1], lasso.cycle[0]) in edges


def test_naive_switcher_violates_phi_with_a_valid_lasso():
    game, spec, strategies, winning = demo()
    naive, ok = demo_contrast()
    assert not naive.ok and ok.ok
    lasso = naive.result.counterexample
    assert lasso is not None and lasso.cycle
    lasso_is_a_path(naive, lasso)
    assert missed_goals(spec, naive, lasso) == [1]           # the office is never visited
    assert spec.m == 0                                        # env assumptions hold trivially
    text = describe_lasso(game, spec, naive, lasso)
    assert 'hub[ρ1]' in text and 'kitchen[ρ2]' in text and 'office' not in text
    # replay the lasso concretely: the region at each step is the next node's strategy
    seq = lasso.prefix + lasso.cycle * 3
    tables = Tables(winning, spec.guarantees)
    k = seq[0]
    g, i, m = int(naive.state[k]), int(naive.active[k]), int(naive.memory[k])
    for nxt in seq[1:]:
        a, m = strategies[i].move(m, g, 0)
        g2 = int(game.delta[g, 0, a])
        i2 = naive_theta(SwitchState(0, i), (g, 0, a, g2), int(naive.active[nxt]), tables).active
        if i2 != i:
            m = strategies[i2].initial_memory
        g, i = g2, i2
        assert (g, i, m) == (naive.state[nxt], naive.active[nxt], naive.memory[nxt])


def test_theta_loop_is_verified_and_explores_all_regions():
    _, loop = demo_contrast()
    assert loop.ok and loop.result.counterexample is None
    assert set(loop.active.tolist()) == {0, 1} and set(loop.visited.tolist()) >= {0, 3}


def test_wrong_claimed_W_is_caught():
    """A strategy that abandons the office from the kitchen, falsely claimed winning."""
    game, spec, strategies, winning = demo()
    trap = strategies[0].action.copy()
    trap[:, 0, 0] = 0                      # from the hub always to the kitchen, never the office
    liar = Strategy(action=trap, memory=strategies[0].memory.copy())
    assert not strategy_region(game, spec, liar).any()
    loop = switched_loop(game, spec, [strategies[0], liar], winning)
    assert not loop.ok
    lasso = loop.result.counterexample
    lasso_is_a_path(loop, lasso)
    assert missed_goals(spec, loop, lasso) == [1]
    # with the true regions the switcher never switches to the liar and verifies
    true_w = [strategy_region(game, spec, s) for s in (strategies[0], liar)]
    assert switched_loop(game, spec, [strategies[0], liar], true_w).ok


def test_missing_action_gives_bad_node_lasso():
    game, spec, strategies, winning = demo()
    act = strategies[1].action.copy()
    act[:, 2, 0] = NO_ACTION               # ρ2 has no output in the office
    broken = Strategy(action=act, memory=strategies[1].memory.copy())
    loop = switched_loop(game, spec, [strategies[0], broken], winning)
    assert not loop.ok and loop.result.counterexample.cycle == []
    assert loop.bad[loop.result.counterexample.prefix[-1]]


# -- random games: θ/τ over several different winning strategies always verifies ------------
def random_game(rng):
    S, E, A = int(rng.integers(4, 9)), int(rng.integers(1, 3)), int(rng.integers(2, 4))
    delta = rng.integers(0, S, size=(S, E, A))
    env_safe = rng.random((S, E)) < 0.9
    sys_safe = rng.random((S, E, A)) < 0.8
    n = int(rng.integers(2, 4))
    goals = tuple(rng.random(S) < 0.35 for _ in range(n))
    assumptions = tuple(rng.random(S) < 0.6 for _ in range(int(rng.integers(0, 2))))
    game = Game(delta=delta, init=np.ones(S, bool))
    return game, GR1(env_safe=env_safe, sys_safe=sys_safe, assumptions=assumptions,
                     guarantees=goals)


def variant(game, spec, rng):
    """A winning strategy for spec via a permuted goal order and permuted output labels."""
    perm_goal = rng.permutation(spec.n)
    perm_out = rng.permutation(game.num_outputs)           # new label k = old perm_out[k]
    g2 = Game(delta=game.delta[:, :, perm_out], init=game.init)
    s2 = GR1(env_safe=spec.env_safe, sys_safe=spec.sys_safe[:, :, perm_out],
             assumptions=spec.assumptions, guarantees=tuple(spec.guarantees[j] for j in perm_goal))
    st = gr1.synthesize(g2, s2, require_init=False)
    action = np.where(st.action >= 0, perm_out[np.maximum(st.action, 0)], NO_ACTION)
    if rng.random() < 0.5:                                   # also knock out some states
        dead = rng.random(game.num_states) < 0.3
        action[:, dead, :] = NO_ACTION
    return Strategy(action=action, memory=st.memory, initial_memory=st.initial_memory)


def test_random_games_theta_always_verifies():
    rng = np.random.default_rng(2024)
    checked = naive_failures = 0
    for _ in range(400):
        game, spec = random_game(rng)
        win = gr1.winning_region(game, spec)
        if not win.any():
            continue
        strategies = [variant(game, spec, rng) for _ in range(int(rng.integers(2, 4)))]
        W = [strategy_region(game, spec, s) for s in strategies]
        start = np.logical_or.reduce(W)
        if not start.any():
            continue
        for paper in (False, True):     # both readings of θ's j = i case are sound
            loop = switched_loop(game, spec, strategies, W, init=start, reset_on_stay=paper)
            assert loop.ok, describe_lasso(game, spec, loop, loop.result.counterexample)
        checked += 1
        naive_failures += not switched_loop(game, spec, strategies, W, rule='naive',
                                            init=start).ok
    assert checked >= 200
    assert naive_failures > 0        # the checker does find naive counterexamples at random


# -- `rsr verify` on a bundle of the demo game (a stand-in domain) -------------------------
class DemoDomain:
    """The demo game as a domain whose bundle claims re-derive: C(ρ, e_j) is the number of
    steps from the hub until ρ first visits goal j, C* the least over the demo's two
    strategies (their vertex optima are the paper's ℓ: one step to either room)."""

    name = 'demo'
    labels = ['k', 'o']
    candidates = np.eye(2)
    assumption2 = True
    costs_meaning = 'steps from the hub until goal j is first visited'
    config_path = None
    round_start = 0
    spec_text = 'GF kitchen & GF office'

    def __init__(self):
        self.game, self.spec, self.strategies, self.winning = demo()

    def fingerprint(self):
        return 'demo-fingerprint'

    def costs(self, strategy):
        g, m, first = 0, strategy.initial_memory, {}
        for step in range(1, 2 * self.game.num_states + 1):
            a, m = strategy.move(m, g, 0)
            g = int(self.game.delta[g, 0, a])
            for j, goal in enumerate(self.spec.guarantees):
                if goal[g]:
                    first.setdefault(j, step)
        return np.array([first.get(j, np.inf) for j in range(self.spec.n)], dtype=float)

    def describe(self, strategy):
        return ' → '.join(self.labels[j] for j in np.argsort(self.costs(strategy)))

    def details(self, strategy):
        return {}

    def optimum(self, p):
        return float(min(self.costs(s) @ p for s in self.strategies))

    def vertex_optimum(self):
        return np.array([self.optimum(e) for e in np.eye(2)])

    def rederive_claims(self, bundle, strategies):
        """No fields beyond the common and the linear ones."""


def demo_bundle(path, strategies, winning):
    from rsr_ros.bundle import format as bundles
    from rsr_ros.core import polytopes as pt
    dom = DemoDomain()
    C = np.array([dom.costs(s) for s in dom.strategies])
    ell, eps = dom.vertex_optimum(), 2.0        # a given ε, above Proposition 1's 0
    data = {
        'schema_version': bundles.SCHEMA_VERSION, 'domain': 'demo', 'labels': ['k', 'o'],
        'candidates': [[1.0, 0.0], [0.0, 1.0]], 'costs': C.tolist(),
        'vertex_optimum': ell.tolist(), 'epsilon': eps, 'epsilon_source': 'given',
        'polytopes': [{'H': H.tolist(), 'b': b.tolist()} for H, b in pt.halfspaces(C, ell, eps)],
        'strategies': [bundles.strategy_entry(i, [1.0 - i, float(i)], s, w)
                       for i, (s, w) in enumerate(zip(strategies, winning))],
        'game': {'num_states': 3, 'num_inputs': 1, 'num_outputs': 2, 'm': 0, 'n': 2,
                 'fingerprint': 'demo-fingerprint', 'initial': [0],
                 'guarantees': [np.flatnonzero(f).tolist() for f in dom.spec.guarantees]},
    }
    bundles.save(str(path), data)


def run_verify(monkeypatch, tmp_path, capsys, strategies, winning):
    from rsr_ros import domains
    from rsr_ros.apps import cli
    monkeypatch.setattr(domains, 'get', lambda name, config=None: DemoDomain())
    demo_bundle(tmp_path / 'bundle.json', strategies, winning)
    rc = cli.main(['verify', '--domain', 'demo', '--bundle', str(tmp_path / 'bundle.json')])
    return rc, capsys.readouterr()


def test_rsr_verify_passes_and_shows_the_naive_contrast(monkeypatch, tmp_path, capsys):
    _, _, strategies, winning = demo()
    rc, out = run_verify(monkeypatch, tmp_path, capsys, strategies, winning)
    assert rc == 0, out.err
    assert 'switched loop' in out.out and 'product states' in out.out
    assert 'naive switcher' in out.out and 'counterexample (expected)' in out.out
    flat = ' '.join(out.out.split())                          # rich wraps long lines
    assert '(hub[ρ1] -> kitchen[ρ2])^ω' in flat and '[hub -> kitchen]' in flat
    assert 'satisfy φ' in out.out


def test_rsr_verify_fails_with_counterexample(monkeypatch, tmp_path, capsys):
    _, _, strategies, winning = demo()
    act = strategies[1].action.copy()
    act[:, 0, 0] = 0                       # ρ2 never goes to the office, yet claims W = all
    liar = Strategy(action=act, memory=strategies[1].memory.copy())
    rc, out = run_verify(monkeypatch, tmp_path, capsys, [strategies[0], liar], winning)
    assert rc == 1
    assert 'strategy ρ2' in out.err and 'office' in out.err and 'switched loop' in out.err


def test_rsr_verify_rejects_a_stale_bundle(monkeypatch, tmp_path, capsys):
    from rsr_ros import domains
    from rsr_ros.apps import cli
    dom = DemoDomain()
    dom.fingerprint = lambda: 'other'
    monkeypatch.setattr(domains, 'get', lambda name, config=None: dom)
    demo_bundle(tmp_path / 'b.json', dom.strategies, dom.winning)
    assert cli.main(['verify', '--domain', 'demo', '--bundle', str(tmp_path / 'b.json')]) == 2
    assert 'fingerprint' in capsys.readouterr().err
