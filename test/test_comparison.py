"""The comparison's policies and measures (issue 17, item 4): the oracle, the expected gap
to C*(p_t) against a hand computation, the ratio to the oracle, and the table."""
from conftest import POLICY_SCHEDULE
import numpy as np
import pytest

from rsr_ros import domains
from rsr_ros.apps.loop import compare as cmp
from rsr_ros.apps.loop import engine as eng
from rsr_ros.apps.loop import policies
from rsr_ros.apps.loop.rounds import completed
from rsr_ros.bundle import format as bundles
from rsr_ros.errors import UsageError
from rsr_ros.sim.config import parse_schedule
from rsr_ros.sim.human import distribution

#: Expected costs summed in different orders (the cost row's dot product, the value
#: iteration's V) agree to this relative tolerance.
COST_TOL = 1e-9


def test_expected_gap_by_hand():
    assert policies.expected_gap([110.0, 120.0], [100.0, 100.0]) == pytest.approx(0.15)
    assert policies.expected_gap([50.0], [40.0]) == pytest.approx(0.25)
    assert np.isnan(policies.expected_gap([], []))
    with pytest.raises(UsageError, match='one each'):
        policies.expected_gap([1.0, 2.0], [1.0])


class Linear:
    """A stand-in domain: C*(p) = p · OPT, counting its calls."""

    OPT = np.array([100.0, 200.0, 400.0])

    def __init__(self):
        self.calls = 0

    def optimum(self, p):
        self.calls += 1
        return float(np.asarray(p) @ self.OPT)


def test_add_gaps_computes_each_optimum_once_and_takes_resynths():
    p0, p1 = [1.0, 0.0, 0.0], [0.5, 0.5, 0.0]
    known = 150.0           # resynth's C*(p1), as it synthesized there
    results = {
        'switching': {'round_beliefs': [p0, p1], 'expected': [120.0, 180.0],
                      'mean_time_to_find': 130.0},
        'resynth': {'round_beliefs': [p0, p1], 'expected': [100.0, 150.0],
                    'mean_time_to_find': 110.0, 'known_optima': [[p1, known]]},
        'oracle': {'round_beliefs': [p0, p1], 'expected': [100.0, 160.0],
                   'mean_time_to_find': 100.0},
    }
    dom = Linear()
    cache = policies.add_gaps(results, dom)
    assert dom.calls == 1 and len(cache) == 2       # p0 once; p1 from resynth
    s = results['switching']
    assert s['optima'] == [100.0, 150.0]
    assert s['expected_gap'] == pytest.approx(((120 - 100) / 100 + (180 - 150) / 150) / 2)
    assert results['resynth']['expected_gap'] == 0.0
    assert s['ratio_to_oracle'] == pytest.approx(1.3)
    assert results['oracle']['ratio_to_oracle'] == 1.0
    row = {**s, 'rounds': 2, 'switches': 1, 'synthesis_cpu_s': 0.0, 'wall_time': 3.0,
           'cpu_time': 2.5, 'violations': {'total': 0, 'assumption_breaches': 1}}
    line = cmp.comparison_table({'switching': row})
    assert '1.300' in line and '0.2000' in line and 'switching' in line and '2.5' in line
    # the library's columns: strategies added and the most held, '–' for the others
    table = cmp.comparison_table({'switching': row, 'library': {
        **row, 'strategies_added': 17, 'library_size_max': 10, 'synthesis_cpu_s': 41.0}})
    switching, library = table.splitlines()[1:]
    assert switching.split()[8:10] == ['–', '–']
    assert '17' in library.split() and '10' in library.split() and '41.0' in library


def test_add_gaps_does_not_solve_the_beliefs_it_is_given():
    """C*(p) given to add_gaps (by p_key) is used as it is: no domain.optimum for those."""
    p0, p1 = [1.0, 0.0, 0.0], [0.5, 0.5, 0.0]
    results = {'switching': {'round_beliefs': [p0, p1, p0], 'expected': [120.0, 180.0, 110.0],
                             'mean_time_to_find': 130.0}}
    dom = Linear()
    given = {policies.p_key(p0): 100.0, policies.p_key(p1): 150.0}
    assert policies.add_gaps(results, dom, given) == given and dom.calls == 0
    assert results['switching']['optima'] == [100.0, 150.0, 100.0]


def test_the_report_reuses_the_optima_it_is_given():
    """``report.optima`` with ``known`` (C*(p) by exact p, the comparison's re-synthesis)
    solves only the other beliefs, each once; a p known only approximately is solved."""
    from rsr_ros.apps.plots import report
    dom = Linear()
    p0, p1, p2 = (1.0, 0.0, 0.0), (0.5, 0.5, 0.0), (0.2, 0.3, 0.5)
    near = (0.5 + 1e-15, 0.5 - 1e-15, 0.0)     # the same p_key, not the same floats
    got = report.optima(dom, [list(p0), list(p1), list(p0), list(p2)],
                        known={p0: 1.5, p1: 2.5, near: 9.0})
    assert got == {p0: 1.5, p1: 2.5, p2: float(np.asarray(p2) @ Linear.OPT)}
    assert dom.calls == 1
    assert report.optima(dom, [list(near)], known={p1: 2.5}) == {
        near: float(np.asarray(near) @ Linear.OPT)} and dom.calls == 2


def test_round_strategies_rules():
    dom = domains.get(eng.DEMO_DOMAIN)
    with pytest.raises(UsageError, match='belief-fed'):
        policies.RoundStrategies('switching', dom)
    with pytest.raises(UsageError, match='true p'):
        policies.RoundStrategies('oracle', dom)
    with pytest.raises(UsageError, match='not one of'):
        policies.RoundStrategies('greedy', dom)
    truth = [np.array([0.7, 0.1, 0.2]), np.array([0.1, 0.7, 0.2])]
    oracle = policies.RoundStrategies('oracle', dom, lambda k: truth[min(k, 1)])
    a, b, c = oracle(0, [1 / 3] * 3), oracle(1, [0.9, 0.05, 0.05]), oracle(2, None)
    assert b is c and a is not b and oracle.syntheses == 2 and oracle.cpu_seconds > 0
    assert a.meta['p'] == pytest.approx(truth[0].tolist())
    resynth = policies.RoundStrategies('resynth', dom)
    s = resynth(0, [0.5, 0.3, 0.2])
    assert resynth(5, [0.5, 0.3, 0.2]) is s and resynth.syntheses == 1
    assert resynth.optima[policies.p_key([0.5, 0.3, 0.2])] == pytest.approx(
        dom.optimum([0.5, 0.3, 0.2]), rel=COST_TOL)
    # by the exact p it synthesized at, the float of domain.optimum there (a report reuses
    # it); the oracle's syntheses are at true p, not at beliefs: none
    assert resynth.exact == {(0.5, 0.3, 0.2): dom.optimum([0.5, 0.3, 0.2])}
    assert oracle.exact == {}


@pytest.fixture(scope='module')
def runs(demo_policies):
    """switching, resynth and oracle, POLICY_ROUNDS (2) rounds on POLICY_SEED, the true p
    changing at round 1 (POLICY_SCHEDULE): conftest's demo_policies, which test_closed_loop
    and test_common_random_numbers read too."""
    dom, every = demo_policies
    out = {p: every[p] for p in ('switching', 'resynth', 'oracle')}
    return dom, parse_schedule(POLICY_SCHEDULE, 3), out


def test_the_oracle_plays_the_optimum_of_each_rounds_true_p(runs):
    dom, schedule, out = runs
    oracle = out['oracle']
    rounds = completed(oracle.rounds)
    assert len(rounds) == 2 and oracle.syntheses == 2
    for r in rounds:
        best = dom.synthesize(distribution(schedule, r.index))
        assert oracle.strategies[r.index] == dom.describe(best)
        assert r.expected == pytest.approx(float(dom.costs(best) @ np.asarray(r.p)),
                                           rel=COST_TOL)
    assert oracle.summary()['navigation'] == 'planner'


def test_expected_gaps_of_a_run_against_a_hand_computation(runs):
    dom, _, out = runs
    bundle = bundles.load(bundles.default_path(dom.name))
    results = {p: r.summary() for p, r in out.items()}
    policies.add_gaps(results, dom)
    # switching: the bundle's cost row of the strategy playing each round, at the belief
    hand = [(float(np.asarray(bundle.C)[r.active] @ np.asarray(r.p)) - dom.optimum(r.p))
            / dom.optimum(r.p) for r in completed(out['switching'].rounds)]
    assert results['switching']['expected_gap'] == pytest.approx(np.mean(hand), rel=1e-9)
    assert results['switching']['expected_gap'] >= -COST_TOL
    # resynth plays the optimum at the belief: no gap; all policies met the same beliefs
    assert abs(results['resynth']['expected_gap']) < COST_TOL
    assert results['switching']['round_beliefs'] == results['oracle']['round_beliefs']
    assert results['oracle']['ratio_to_oracle'] == 1.0
    assert results['resynth']['ratio_to_oracle'] == pytest.approx(
        results['resynth']['mean_time_to_find'] / results['oracle']['mean_time_to_find'])


#: Summary fields that time the run rather than describe what it did.
TIMING_FIELDS = ('wall_time', 'cpu_time', 'real_time_factor', 'synthesis_cpu_s')


def test_a_comparison_run_beside_other_work_gives_what_it_gives_alone():
    """``rsr demo`` forks the comparison's workers, runs its loop, and collects them in a
    thread: the same summaries as one process running the policies in turn."""
    import multiprocessing
    import signal
    which = ('switching', 'oracle')
    alone = cmp.Comparison(5, 1, workers=1, which=which)
    assert not alone.background
    ahead = alone.wait()
    beside = cmp.Comparison(5, 1, workers=2, which=which)
    assert beside.background
    behind = cmp._waiting(beside)()
    assert list(behind) == list(which)

    def what(out):
        return {p: {k: v for k, v in s.items() if k not in TIMING_FIELDS}
                for p, s in out.items()}
    assert what(behind) == what(ahead)
    # the C*(p) by exact p ride along to the parent and leave the summaries (none here:
    # no resynth), so the results are the summaries, as written to comparison.json
    assert alone.exact_optima == beside.exact_optima == {}
    assert all(cmp.EXACT_OPTIMA not in s for s in (*ahead.values(), *behind.values()))
    stopped = cmp.Comparison(5, 3, workers=2, which=which)     # the loop failed: cancel
    workers = stopped.batch.processes()
    assert len(workers) == 2
    stopped.cancel()
    # cancel returns with every worker reaped: nothing left to join, exit codes known
    assert [proc.exitcode for proc in workers] == [-signal.SIGTERM] * 2
    assert not set(workers) & set(multiprocessing.active_children())


def test_the_reports_optima_in_worker_processes_are_the_exact_ones():
    """``report.optima`` (C*(p) per round of a run's report) forks workers for a registered
    domain: the same floats as one synthesis after another, each distinct p once."""
    from rsr_ros.apps.plots import report
    dom = domains.get(eng.DEMO_DOMAIN)
    assert domains.key_of(dom) == (eng.DEMO_DOMAIN, None)
    ps = [[0.7, 0.1, 0.2], [0.1, 0.7, 0.2], [0.7, 0.1, 0.2]]
    got = report.optima(dom, ps)
    assert got == {(0.7, 0.1, 0.2): dom.optimum(ps[0]), (0.1, 0.7, 0.2): dom.optimum(ps[1])}


def test_a_comparison_hands_over_resynths_optima_by_exact_p():
    """What ``rsr demo`` gives its loop's report: resynth's C*(p_t) keyed by the exact
    belief, the same floats as the optima of its expected gap."""
    run = cmp.Comparison(5, 1, workers=1, which=('resynth',))
    s = run.wait()['resynth']
    assert cmp.EXACT_OPTIMA not in s and s['rounds'] == 1
    assert run.exact_optima[tuple(s['round_beliefs'][0])] == s['optima'][0]


def test_the_reports_optima_wait_for_the_comparison_only_when_asked():
    """``rsr demo``'s report replays its log first and waits for the comparison's C*(p)
    only when it looks them up (the replay runs beside the comparison's last rounds)."""
    from rsr_ros.apps.plots import report
    dom = domains.get(eng.DEMO_DOMAIN)
    p = (0.7, 0.1, 0.2)
    calls = []
    later = cmp.AfterReplay(lambda: calls.append(1) or {p: 12.5})
    assert calls == []                      # nothing waited for yet
    assert report.optima(dom, [list(p), list(p)], later) == {p: 12.5}
    assert p in later and later[p] == 12.5 and dict(later) == {p: 12.5}
    assert calls == [1]                     # waited once
