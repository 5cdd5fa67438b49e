"""The library policy in the in-process engine (issue 17, item 4): switching plus the runtime
strategy library in deterministic mode, its worker a real process.

On the test service robot (the engine's default domain) one synthesis takes ~0.05 s, so two
rounds request and adopt several strategies in seconds.
"""
import numpy as np
import pytest
from test_horizon import watch

from rsr_ros.apps.loop import engine as eng
from rsr_ros.apps.loop import policies
from rsr_ros.apps.loop.rounds import completed
from rsr_ros.core.library import short_id
from rsr_ros.errors import UsageError
from rsr_ros.runtime.library import LibrarySettings

SEED, ROUNDS = 7, 3
#: A worker this slow per synthesis (s) must not change a decision (deterministic mode).
SLOW_WORKER_S = 0.3
#: Fields of a library message that measure the worker (time), not what it decided.
TIMING = ('seconds', 'cpu_seconds')


def settings(**kw):
    return LibrarySettings(**{**policies.LIBRARY.__dict__, **kw})


@pytest.fixture(scope='module')
def watched():
    """The library run, every input checked against the lock-step horizon before it."""
    with pytest.MonkeyPatch.context() as mp:
        seen = watch(mp)
        return eng.Engine('library', SEED, ROUNDS).run(), seen


@pytest.fixture(scope='module')
def run(watched):
    return watched[0]


def test_free_charge_steps_only_where_the_library_has_settled(watched):
    """Adoptions at legal switching points: every deciding input met the horizon, or was a
    free charge step (the library had nothing to apply or request there)."""
    result, seen = watched
    assert any(m['event'] == 'adopted' for _, m in result.library)
    assert seen['deciding'] > 20 and seen['free'] > 5
    assert seen['missed'] == [], seen['missed'][:3]


def decided(result):
    """What a run decided, less the worker's timings and the start record's settings."""
    decisions = [{**d, 'library': {k: v for k, v in d['library'].items() if k != 'settings'}}
                 for d in result.decisions]
    return (result.inputs, decisions,
            [(t, {k: v for k, v in m.items() if k not in TIMING}) for t, m in result.library])


def test_a_held_strategy_is_adopted_at_the_decision_its_message_names(run):
    adopted = [m for _, m in run.library if m['event'] == 'adopted']
    assert adopted, [m['event'] for _, m in run.library]
    for m in adopted:
        # the checkpoint before decision seq applied it: that decision names it, the one
        # before does not know it yet
        d = run.decisions[m['seq']]
        assert short_id(m['id']) in d['library']['adopted'], (m['seq'], d['library'])
        assert d['kind'] == 'step'
        assert d['library']['size'] >= run.decisions[m['seq'] - 1]['library']['size']
    # a learned strategy is played: some decision's active strategy is an adopted id
    learned = {short_id(m['id']) for m in adopted}
    assert any(d['library']['to_id'] in learned for d in run.decisions)


def test_a_slow_worker_changes_no_decision(run):
    slow = eng.Engine('library', SEED, ROUNDS, library=settings(delay_s=SLOW_WORKER_S)).run()
    assert decided(slow) == decided(run)
    assert slow.library_stats['synthesis_wall_seconds'] >= \
        SLOW_WORKER_S * slow.library_stats['requests'] * 0.5


def test_stats_count_the_adoptions_and_the_cap_bounds_the_set(run):
    stats, events = run.library_stats, [m['event'] for _, m in run.library]
    assert stats['strategies_added'] == events.count('adopted') > 0
    offline = len(run.strategies) - stats['strategies_added']
    assert offline == len(eng.Engine('switching').bundle['strategies'])
    assert offline < stats['library_size_max'] <= policies.LIBRARY.cap
    assert run.synthesis_cpu_s == stats['synthesis_cpu_seconds'] > 0.0
    s = run.summary()
    assert (s['strategies_added'], s['library_size_max']) == (
        stats['strategies_added'], stats['library_size_max'])
    assert isinstance(s['strategies_added'], int) and isinstance(s['library_size_max'], int)
    small = eng.Engine('library', SEED, ROUNDS, library=settings(cap=offline + 1)).run()
    assert small.library_stats['library_size_max'] == offline + 1
    assert any(m.get('evicted') for _, m in small.library)
    assert small.violations.total == 0


def test_each_round_is_costed_with_the_strategy_that_played_it(run):
    """Round.active indexes every strategy held in the run (offline, then as adopted)."""
    rows = list(np.asarray(eng.Engine('switching').bundle.C, float))
    rows += [np.asarray(m['costs'], float) for _, m in run.library if m['event'] == 'adopted']
    done = completed(run.rounds)
    assert len(done) == ROUNDS and run.violations.total == 0
    for r in done:
        assert r.expected == pytest.approx(float(rows[r.active] @ np.asarray(r.p)))
    assert any(r.active >= len(rows) - run.library_stats['strategies_added'] for r in done)


def test_library_settings_only_for_the_library_policy():
    with pytest.raises(UsageError, match="policy 'switching'"):
        eng.Engine('switching', library=settings())
