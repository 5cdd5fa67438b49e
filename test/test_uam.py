"""UAM domain (paper §V-B): game, cost, strategy search, θ under adversarial switching,
estimator, experiment — on a reduced hub so that everything runs in seconds."""
import json

import numpy as np
import pytest

from rsr_ros.apps.experiments import uam as ux, uam_library, uam_liveness
from rsr_ros.core.check import check_strategy
from rsr_ros.core.game import Strategy
from rsr_ros.core.verify_switching import switched_loop
from rsr_ros.domains.uam import HOLD, NONE, UAM
from rsr_ros.errors import ConfigError
from rsr_ros.runtime.synthesis_cache import SynthesisCache
from rsr_ros.runtime.worker import SynthesisWorker, WorkerSpec

#: Monte Carlo cost estimates must match the exact Markov-chain cost this closely (relative).
MC_TOL = 0.05
#: Exact costs computed two ways agree to this tolerance.
EXACT_TOL = 1e-7
#: Seconds the slowed synthesis worker waits before each request (a loaded machine).
SLOW_WORKER_S = 0.2
#: A worker time limit every synthesis exceeds (it sleeps HUNG_WORKER_S first).
TIGHT_LIMIT_S, HUNG_WORKER_S = 0.3, 5.0

SMALL = """
hub: {max_requests: 2, max_landings: 1, landing_minutes: 2, age_cap: 2, diversion_minutes: 15}
candidates:
  - [0.2, 0.2, 0.2, 0.4]
  - [0.45, 0.1, 0.1, 0.35]
  - [0.1, 0.1, 0.5, 0.3]
search: {weight_step: 0.25, patience: [1, 2], scores: [count, age], cost_grid: 0.1}
exact: {d_start: 3, d_max: 8, tolerance: 1.0e-6, stall_tolerance: 0.001, stall_steps: 2,
        growth: 0.5, worst_case_cap: 8}
experiment: {minutes: 90, runs: 6, seed: 7, initial: 0, change_at: 30,
             changed: [0.05, 0.5, 0.15, 0.3], return_at: 60, forgetting: 0.9,
             prior: [0.5, 0.5, 0.5, 0.5], window: 5}
"""


@pytest.fixture(scope='module')
def small(tmp_path_factory):
    path = tmp_path_factory.mktemp('uam') / 'uam.yaml'
    path.write_text(SMALL)
    return UAM.from_config(str(path))


def power_cost(d, st, p, steps=20000):
    """Independent exact cost: power iteration on the lazy chain over (memory, state),
    built node by node."""
    S, M = d.game.num_states, st.num_memory
    nxt = np.zeros((M * S, M * S))
    for m in range(M):
        for s in range(S):
            for e in range(4):
                if p[e] == 0:
                    continue
                e_eff = e if d.spec.env_safe[s, e] else NONE
                a, m2 = st.action[m, s, e_eff], st.memory[m, s, e_eff]
                nxt[m * S + s, m2 * S + d.game.delta[s, e_eff, a]] += p[e]
    pi = np.zeros(M * S)
    pi[st.initial_memory * S + np.flatnonzero(d.game.init)[0]] = 1.0
    for _ in range(steps):                   # lazy (π + πP)/2: aperiodic, same fixpoint
        pi = 0.5 * (pi + pi @ nxt)
    avg = pi.reshape(M, S).sum(0)
    L = avg @ d.fields['n']
    full = avg @ (d.fields['n'].sum(1) >= d.hub.R)
    return float((L + np.asarray(p[:3]) * full * d.hub.H).max())


def test_game_follows_the_spec(small):
    g, spec, f = small.game, small.spec, small.fields
    full = f['n'].sum(1) >= small.hub.R
    assert not spec.env_safe[full, :3].any() and spec.env_safe[:, NONE].all()
    # a grant needs a waiting aircraft after the arrival and fewer than M landing
    for s in range(g.num_states):
        for e in np.flatnonzero(spec.env_safe[s]):
            n = f['n'][s] + (np.eye(3, dtype=int)[e] if e < 3 else 0)
            for a in range(3):
                assert spec.sys_safe[s, e, a] == (n[a] >= 1 and f['busy'][s] < small.hub.M)
            assert spec.sys_safe[s, e, HOLD]
    for F, j in zip(spec.guarantees, range(3)):
        assert np.array_equal(F, f['a'][:, j] == 0)
    assert small.win.all(), 'realizable from every state, without env liveness assumptions'


def test_cost_matches_independent_evaluations(small):
    p = np.array([0.3, 0.15, 0.1, 0.45])
    for st in (small.family()[0], small.family()[-1], small.uninformed()):
        if st.num_memory == 1:
            assert abs(power_cost(small, st, p) - small.evaluate(st, p)) < EXACT_TOL
    # Monte Carlo with real FIFO aircraft (no Little's law) agrees with the exact cost
    st = small.synthesize(p)
    T, runs = 3000, 40
    rng = np.random.default_rng(3)
    arrivals = (rng.random((T, runs))[:, :, None] >= np.cumsum(p)[None, None, :3]).sum(2)
    sim = ux.simulate(small, ux._Fixed([st], lambda _t: 0), arrivals)
    lo = 200                                               # drop the start-up transient
    est, _, _ = ux.weighted_delay(sim, np.tile(p, (T, 1)), lo, T - 50)
    assert abs(est - small.evaluate(st, p)) < MC_TOL * small.evaluate(st, p)


def test_each_candidate_optimal_at_its_own_p(small):
    """Exact synthesis beats every member of the priority family (independent evaluator),
    is verified and costs its d-trace's last LP, rounded (LP values fall with d); at a
    single-vertiport p the liveness-free bound is attained (provably optimal)."""
    fam = small.family()
    assert fam and all(check_strategy(small.game, small.spec, s, small.win).ok for s in fam)
    for p in small.candidates:
        st, trace = small.synthesize(p, with_costs=True)
        brute = min(power_cost(small, s, p) for s in fam)
        assert st.meta['cost'] <= brute + EXACT_TOL
        assert abs(power_cost(small, st, p) - st.meta['cost']) < 1e-6
        assert trace[-1]['exact'] == st.meta['cost']        # the last (least) LP's, rounded
        lps = [t['lp'] for t in trace if t['lp'] is not None]
        assert all(b <= a + EXACT_TOL for a, b in zip(lps, lps[1:]))
        assert st.meta['lp_value'] == lps[-1] <= st.meta['cost'] + EXACT_TOL
        assert small.lower_bound(p) <= st.meta['cost'] + EXACT_TOL
        assert check_strategy(small.game, small.spec, st, small.win).ok
    for p in ([0.5, 0, 0, 0.5], [0, 0.3, 0, 0.7]):
        st = small.synthesize(p)
        assert abs(st.meta['cost'] - small.lower_bound(p)) < 1e-6


def test_synthesis_warm_started_from_held_strategies_is_as_good(small):
    """synthesize(p, warm=...) with the candidates' strategies (a library's): the same bounds
    and LP value as a cold start, a verified strategy whose exact cost (checked by power
    iteration) is no lower than the LP value and within the rounding's tolerance of it."""
    held = [small.synthesize(q) for q in small.candidates]
    p = np.array([0.05, 0.5, 0.15, 0.3])
    cold, warm = small.synthesize(p), small.synthesize(p, warm=held)
    assert warm.meta['d'] == cold.meta['d']
    assert abs(warm.meta['lp_value'] - cold.meta['lp_value']) < 1e-9
    assert check_strategy(small.game, small.spec, warm, small.win).ok
    assert abs(power_cost(small, warm, p) - warm.meta['cost']) < 1e-6
    assert warm.meta['lp_value'] - EXACT_TOL <= warm.meta['cost'] <= warm.meta['lp_value'] * (
        1 + 1e-4)


def _padded(strategies):
    """Action and memory tables of strategies stacked to a common memory size."""
    M = max(s.num_memory for s in strategies)

    def pad(t):
        return np.concatenate([t, np.repeat(t[:1], M - len(t), axis=0)])
    return (np.stack([pad(s.action) for s in strategies]),
            np.stack([pad(s.memory) for s in strategies]))


def test_theta_never_starves_under_adversarial_switching(small):
    cands = [small.synthesize(p) for p in small.candidates]
    uni = small.uninformed()
    rotations = [Strategy(uni.action, uni.memory, k) for k in range(3)]   # A-, B-, C-first
    mix = cands + rotations
    # switching at once whenever the region changes can starve a vertiport ...
    assert not switched_loop(small.game, small.spec, mix, [small.win] * 6, rule='naive').ok
    # ... θ (switch only once all three goals were met) never does, for any region sequence
    loop = switched_loop(small.game, small.spec, mix, [small.win] * 6, rule='theta')
    assert loop.ok, loop.result.message
    bound = [uam_liveness.wait_bound(loop.state, loop.src, loop.dst, F)
             for F in small.spec.guarantees]
    # a random adversary choosing τ's region every minute stays within the proved bound
    from rsr_ros.core.switching import Tables, theta_many
    tables = Tables([small.win] * 6, small.spec.guarantees)
    rng = np.random.default_rng(11)
    runs, T = 200, 400
    g = np.full(runs, int(np.flatnonzero(small.game.init)[0]))
    V, i = np.full(runs, tables.full), rng.integers(0, 6, runs)
    m = np.array([mix[k].initial_memory for k in i])
    act, mem = _padded(mix)
    unmet, worst = np.zeros((runs, 3), int), np.zeros(3, int)
    F = np.array(small.spec.guarantees)
    for _ in range(T):
        e = rng.integers(0, 4, runs)                        # any allowed input sequence
        e = np.where(small.spec.env_safe[g, e], e, NONE)
        a, m2 = act[i, m, g, e], mem[i, m, g, e]
        assert small.spec.sys_safe[g, e, a].all()
        g2 = small.game.delta[g, e, a]
        V2, i2 = theta_many(tables, V, i, g, g2, rng.integers(0, 6, runs))
        assert np.all((i2 == i) | (V == tables.full)), 'a switch before all goals were met'
        m = np.where(i2 == i, m2, np.array([mix[k].initial_memory for k in i2]))
        g, V, i = g2, V2, i2
        unmet = np.where(F[:, g].T, 0, unmet + 1)
        worst = np.maximum(worst, unmet.max(0))
    assert np.all(worst <= bound)


def test_restart_waits_are_the_longest_unmet_stretches_of_the_reached_loop(small):
    """restart_waits (reverse topological order on the loop it explores from every restart)
    equals an iterated relaxation on the nodes found independently by breadth-first search on
    core.check's whole loop; the switched bound adds the two largest."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import breadth_first_order
    from rsr_ros.core.check import strategy_loop
    strategies = [small.synthesize(p) for p in small.candidates] + [small.uninformed()]
    waits = []
    for st in strategies:
        ns, src, dst, _bad, nm = strategy_loop(small.game, small.spec, st)
        n, starts = len(ns), np.flatnonzero(nm == st.initial_memory)
        g = csr_matrix((np.ones(len(src) + len(starts)), (np.r_[src, np.full(len(starts), n)],
                                                          np.r_[dst, starts])), (n + 1, n + 1))
        reach = np.zeros(n + 1, dtype=bool)
        reach[breadth_first_order(g, n, return_predecessors=False)] = True
        mine = uam_liveness.restart_waits(small, st, small.win)
        ref = []
        for F in small.spec.guarantees:
            out = ~F[ns] & reach[:n]
            e = out[src] & out[dst]
            length = out.astype(np.int64)
            for _ in range(n + 1):                      # relaxation until nothing changes
                nxt = length.copy()
                np.maximum.at(nxt, src[e], length[dst[e]] + 1)
                if np.array_equal(nxt, length):
                    break
                length = nxt
            ref.append(int(length.max()))
        assert mine == ref
        waits.append(mine)
    W = np.sort(np.array(waits), axis=0)
    assert uam_liveness.switched_bound(waits) == (W[-1] + W[-2]).tolist()
    assert uam_liveness.switched_bound(waits[:1]) == waits[0]


def test_grid_point_is_a_distribution_inside_the_simplex():
    for p in ([0.05, 0.5, 0.15, 0.3], [0.0, 0.0, 0.01, 0.99], [0.26, 0.24, 0.25, 0.25]):
        q = uam_library.grid_point(p, 10)
        assert abs(q.sum() - 1) < 1e-12 and q.min() >= 0.1 - 1e-12
        assert np.allclose(q * 10, np.rint(q * 10))
    assert np.allclose(uam_library.grid_point([0.1, 0.4, 0.1, 0.4], 10), [0.1, 0.4, 0.1, 0.4])


def test_estimator_converges():
    p = np.array([0.15, 0.35, 0.1, 0.4])
    rng = np.random.default_rng(5)
    est = ux.DirichletEstimator([0.5] * 4, forgetting=1.0, runs=1)
    for e in rng.choice(4, size=20000, p=p):
        est.update([e])
    assert np.abs(est.mean()[0] - p).max() < 0.01
    # with forgetting it tracks a change: 200 runs, error after 200 minutes of the new p
    q = np.array([0.5, 0.05, 0.15, 0.3])
    est = ux.DirichletEstimator([0.5] * 4, forgetting=0.97, runs=200)
    for _ in range(150):
        est.update(rng.choice(4, size=200, p=p))
    for _ in range(200):
        est.update(rng.choice(4, size=200, p=q))
    assert np.abs(est.mean().mean(0) - q).max() < 0.03


def test_experiment_is_reproducible_and_violation_free(small, tmp_path):
    """Every policy, the library's too: the second run's worker is slowed down (a loaded
    machine), and the numbers, adoptions included, are the same."""
    out = []
    for k in range(2):
        slow = SynthesisCache(SynthesisWorker(WorkerSpec(small.name, small.config_path,
                                                         delay_s=SLOW_WORKER_S),
                                              supersede=False)) if k else None
        try:
            s = ux.run(small, str(tmp_path / f'f{k}.png'), str(tmp_path / f's{k}.json'),
                       bundle_path=str(tmp_path / 'bundle.json'), synthesis=slow)
        finally:
            if slow is not None:
                slow.close()
        out.append(s)
        assert (tmp_path / f'f{k}.png').stat().st_size > 10_000
    assert out[0]['violations']['total'] == 0
    assert out[0]['phases'] == out[1]['phases']
    lib = [{k: v for k, v in s['library'].items() if 'seconds' not in k} for s in out]
    assert lib[0] == lib[1]
    assert lib[0]['adopted_by_phase']['during'] > 0, 'the library adopts during the change'
    assert lib[0]['synthesized_points'] == out[0]['library']['synthesized_strategies'] > 0
    assert out[0]['library']['synthesis_cpu_seconds'] > 0
    # the worker process's own CPU time (reaped at the end) covers what its syntheses report
    assert out[0]['library']['worker_cpu_seconds'] >= out[0]['library']['synthesis_cpu_seconds']
    syn = out[0]['library']
    assert 0 < syn['synthesis_cpu_seconds_max'] <= syn['synthesis_cpu_seconds']
    assert 0 < lib[0]['library_size_max'] <= lib[0]['cap']
    assert lib[0]['synthesized_points'] < lib[0]['requests'], 'runs share syntheses'
    assert 'library' in out[0]['violations']['proved_bound_minutes']
    b = json.loads((tmp_path / 'bundle.json').read_text())
    assert b['assumption2'] is False and len(b['costs']) == 3
    C = np.array(b['costs'])
    assert np.allclose(C.diagonal(), C.min(axis=0))      # ρ_i is the best candidate at p_i


def test_syntheses_past_the_time_limit_leave_the_runs_on_theta_tau(small, tmp_path):
    """Every synthesis times out: the worker is restarted, every run keeps θ/τ over the
    candidates (the library policy plays exactly as switching does), nothing is added, the
    time-outs are counted per point and per request, and no run violates φ."""
    hung = SynthesisCache(SynthesisWorker(WorkerSpec(small.name, small.config_path,
                                                     time_limit=TIGHT_LIMIT_S,
                                                     delay_s=HUNG_WORKER_S), supersede=False))
    try:
        s = ux.run(small, str(tmp_path / 'f.png'), str(tmp_path / 's.json'),
                   bundle_path=str(tmp_path / 'bundle.json'), synthesis=hung, runs=2)
    finally:
        hung.close()
    lib = s['library']
    assert lib['requests'] > 0 and lib['synthesized_points'] > 0
    assert lib['synthesis_failures'] == {'timeout': lib['synthesized_points']}
    assert [st for _p, st in lib['failed_points']] == ['timeout'] * lib['synthesized_points']
    assert lib['failed_requests'] == {'timeout': lib['synthesized_points']}
    assert lib['strategies_added'] == 0 and lib['library_size_max'] == 3
    assert lib['time_limit_seconds'] == TIGHT_LIMIT_S
    for row in s['phases'].values():
        assert row['library'] == row['switching']
    assert s['violations']['total'] == 0


def test_rsr_uam_prints_every_policy_and_the_library(small, tmp_path, capsys):
    """`rsr uam` on the small hub: the four policies per phase and the library's line."""
    from rsr_ros.apps import cli
    assert cli.main(['uam', '--config', small.config_path, '--runs', '2',
                     '--bundle', str(tmp_path / 'b.json'), '--out', str(tmp_path / 'f.png')]) == 0
    text = ' '.join(capsys.readouterr().out.split())
    for name in ux.POLICIES:
        assert text.count(f'{name} ') >= 3, name                # one cell per phase
    s = json.loads((tmp_path / 'uam_summary.json').read_text())['library']
    assert f'library: {s["strategies_added"]} strategies added' in text
    assert f'{s["synthesized_points"]} syntheses' in text
    assert f'limit {uam_library.TIME_LIMIT_S} s' in text
    assert s['worker_cpu_seconds'] > 0


def test_committed_bundle_is_current_and_verified():
    from rsr_ros.bundle import format as bundles
    from rsr_ros.domains.synthesis import is_stale
    d = UAM.from_config()
    path = bundles.default_path('uam')
    assert is_stale(d, path) is None, 'run `rsr synth --domain uam`'
    b = bundles.load(path)
    C = np.array(b['costs'])
    assert np.allclose(C.diagonal(), C.min(axis=0))
    for i in range(len(b['strategies'])):
        assert check_strategy(d.game, d.spec, b.strategy(i), d.game.init).ok
        assert b['strategies'][i]['lower_bound'] <= C[i, i] + EXACT_TOL


@pytest.mark.parametrize('edit, field', [
    (('max_landings: 1', 'max_landings: 0'), 'hub.max_landings'),
    (('[0.2, 0.2, 0.2, 0.4]', '[0.2, 0.2, 0.2, 0.5]'), 'candidates[0]'),
    (('patience: [1, 2]', 'patience: [1, 9]'), 'search.patience'),
])
def test_config_errors_name_the_field(tmp_path, edit, field):
    path = tmp_path / 'bad.yaml'
    path.write_text(SMALL.replace(*edit))
    with pytest.raises(ConfigError, match=field.replace('[', r'\[').replace(']', r'\]')):
        UAM.from_config(str(path))
