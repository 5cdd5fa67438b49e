"""The runtime strategy library (issue 17 items 1–3): the maths of a growing set, adoption at
legal switching points, dedupe, the cap and eviction, a crashing or hanging worker,
deterministic decisions whatever the worker's speed, replay without synthesis, merging into a
bundle, and certificates that contain C*(p).

The test service robot (conftest ``loaded``) synthesizes in ~0.05 s; the worker tests start
real synthesis processes (``spawn``), a few seconds each.
"""
import json
import os
import signal
import time
from types import SimpleNamespace

from conftest import synthetic
import numpy as np
import pytest
from test_replay import _rewrite, replay_text
from test_runtime import Driver

from rsr_ros.apps.cli import main as rsr
from rsr_ros.apps.loop.record import encoder, write_run
from rsr_ros.bundle import format as bundles
from rsr_ros.core import polytopes
from rsr_ros.core.library import (Held, LibraryFull, NEAR_TV, offline_held, short_id,
                                  strategy_hash, StrategyLibrary)
from rsr_ros.domains.integrity import check_bundle
from rsr_ros.logs import replay
from rsr_ros.logs.reader import LogError
from rsr_ros.runtime.belief import BeliefFilter
from rsr_ros.runtime.library import LibrarySettings
from rsr_ros.runtime.mission import MissionRuntime
from rsr_ros.runtime.worker import OK, Outcome, SynthesisWorker, synthesize_checked, WorkerSpec

LABELS = ['R1', 'R4', 'R8']
#: A belief the offline candidates serve badly (certified gap > 0.5 on the test bundle).
FAR = [0.45, 0.45, 0.1]
#: 0.05 (TV) from candidate 1, whose strategy is also optimal here: a duplicate.
NEAR_CANDIDATE_1 = [0.75, 0.05, 0.2]
#: Relative slack on "lower ≤ C*(p) ≤ upper" (float sums of the same terms).
REL_TOL = 1e-9


class InlineSource:
    """The worker's own synthesis and check, run in this process on submit: every outcome
    is ready at once (the fast tests; the worker tests below run the real process)."""

    def __init__(self, domain):
        self.domain, self.done, self.submitted = domain, [], []

    def start(self):
        pass

    def pump(self):
        pass

    def close(self):
        pass

    def submit(self, requests):
        for r in requests:
            self.submitted.append(r)
            msg, strategy, win = synthesize_checked(self.domain, r.p)
            self.done.append(Outcome(r.serial, r.p, OK, '', msg, strategy, win))

    def collect(self, seq=None):
        out, self.done = self.done, []
        return out

    def wait(self, timeout=None):
        return self.collect()


class LibraryDriver(Driver):
    """The scripted robot of test_runtime, releasing holds (the in-process engine's way), with
    a belief filter that ends each round, publishes p and forecasts the next round's."""

    def __init__(self, rt, humans, forecast=True, beliefs=True):
        super().__init__(rt, humans[0])
        self.humans, self.forecast, self.found = list(humans), forecast, 0
        self.beliefs, self.initial = beliefs, rt.start       # the record before any input
        self.filt = BeliefFilter(LABELS)
        self.trace, self.library = [], []

    def send(self, kind, *args):
        self.t += 1.0
        self.events.append((kind, self.t, *args))
        update = self.rt.feed(kind, self.t, *args)
        assert update.rejected is None, update.rejected
        n = len(update.decisions)
        self.decisions += update.decisions
        self.library += [(self.t, m) for m in update.library]
        if self.rt.holding:
            more = self.rt.wait_library()
            self.decisions += more.decisions
            self.library += [(self.t, m) for m in more.library]
            n += len(more.decisions)
            assert not self.rt.holding
        self.trace.append((len(self.events) - 1, n))
        return update

    def begin(self):
        self.send('battery', 100.0)
        self.send('belief', [float(v) for v in self.filt.p], LABELS)
        if self.forecast:
            self.send('forecast', self.filt.forecast().tolist(), LABELS)

    def answer(self):
        kind, arg = self.rt.need
        if kind == 'observation' and arg == self.human:
            update = self.send('observation', arg, True)
            self.found += 1
            self.filt.end_round(arg)
            self.human = self.humans[self.found % len(self.humans)]
            if self.beliefs:
                self.send('belief', [float(v) for v in self.filt.p], LABELS)
            if self.forecast:
                self.send('forecast', self.filt.forecast().tolist(), LABELS)
            return update
        return super().answer()

    def rounds(self, n, limit=2000):
        while self.found < n:
            assert len(self.decisions) < limit, self.rt.waiting
            self.answer()
        return self

    def result(self):
        """What write_run needs of a LoopResult."""
        return SimpleNamespace(inputs=self.events, trace=self.trace, truths=[(0.0, 'R4')],
                               decisions=[self.initial.as_dict()]
                               + [d.as_dict() for d in self.decisions], library=self.library)


def runtime(loaded, source='inline', **settings):
    """A runtime with the library on the test bundle; ``source`` 'inline' (InlineSource),
    None (the default worker process) or a source."""
    bundle, domain = loaded
    lib = LibrarySettings(**settings)
    return MissionRuntime(bundle, domain, belief_timeout=0.0, library=lib,
                          library_source=InlineSource(domain) if source == 'inline' else source)


def events(drv):
    return [m['event'] for _, m in drv.library]


def library_of(loaded):
    bundle, _ = loaded
    ids = [strategy_hash(bundle.strategy(i)) for i in range(len(bundle['strategies']))]
    return StrategyLibrary(offline_held(bundle.C, bundle.P, ids), bundle.ell,
                           float(bundle['epsilon']))


# -- the maths ---------------------------------------------------------------------------------
def test_certificate_holds_on_a_grid_and_is_never_wider_than_theorem1():
    R, C, ell, cand, oracle = synthetic(n=3, K=12, N=4, seed=3)
    eps = polytopes.proposition1_epsilon(C, ell, cand)
    lib = StrategyLibrary(offline_held(C, cand, [f'c{i}' for i in range(4)]), ell, eps)
    for k, q in enumerate(np.random.default_rng(5).dirichlet(np.ones(3), size=4)):
        lib.note(q, oracle(q))
        if lib.duplicate(oracle(q)) is None:
            lib.add(Held(f'l{k}', q, oracle(q), False), active=0)
    grid = [np.array([a, b, 20 - a - b]) / 20 for a in range(21) for b in range(21 - a)]
    tighter = 0.0
    for p in grid:
        cert, star = lib.certificate(p), float(np.min(R @ p))
        assert cert.lower <= star * (1 + REL_TOL) and star <= cert.upper * (1 + REL_TOL), p
        assert cert.upper == pytest.approx(float(np.min(lib.C @ p)))
        if cert.theorem1 is not None:           # Theorem 1 alone, relative to the set
            low, up = cert.theorem1
            assert cert.lower >= low and cert.upper <= up + 1e-12
            tighter += cert.lower - low
    assert tighter > 0.0                # the envelope beats Theorem 1 somewhere


def test_certificate_contains_the_exact_optimum_of_the_service_robot(loaded):
    bundle, domain = loaded
    lib = library_of(loaded)
    for k, q in enumerate((FAR, [0.2, 0.3, 0.5])):
        msg, _, _ = synthesize_checked(domain, q)
        lib.note(q, msg['costs'])
        lib.add(Held(msg['id'], np.array(q), np.array(msg['costs']), False, serial=k), 0)
    for a in range(5):
        for b in range(5 - a):
            p = np.array([a, b, 4 - a - b]) / 4
            cert, star = lib.certificate(p), domain.optimum(p)     # exact re-synthesis
            assert cert.lower <= star * (1 + REL_TOL) <= cert.upper * (1 + 2 * REL_TOL), p
            if cert.theorem1 is not None:
                assert cert.theorem1[0] <= cert.lower and cert.upper <= cert.theorem1[1]
    assert lib.certificate(FAR).gap == pytest.approx(0.0, abs=1e-9)   # C* known there


def test_a_learned_strategy_gets_its_polytope_relative_to_the_current_set(loaded):
    bundle, domain = loaded
    lib = library_of(loaded)
    eps, ell = float(bundle['epsilon']), bundle.ell
    for q in (FAR, [0.15, 0.1, 0.75]):
        msg, _, _ = synthesize_checked(domain, q)
        row = np.array(msg['costs'])
        k, _ = lib.add(Held(msg['id'], np.array(q), row, False), 0)
        # p_k ∈ S_k iff Proposition 1's condition holds for it (ε kept)
        assert lib.members(q)[k] == bool((row - ell) @ q <= eps + 1e-9)
        H, b = lib.polytopes()[k]
        assert H.shape == (len(lib.held) + 1, 3) and b[-1] == eps
        assert np.allclose(H[:-1], row - lib.C) and np.allclose(H[-1], row - ell)
    # the offline S_i are intersected with the new rows: a candidate stays inside its own
    assert all(lib.members(bundle.P[i])[i] for i in range(3))


def test_duplicates_and_near_points_are_not_added_or_requested(loaded):
    lib = library_of(loaded)
    _, domain = loaded
    msg, _, _ = synthesize_checked(domain, NEAR_CANDIDATE_1)
    assert lib.duplicate(msg['costs']) == 0
    before = len(lib.points)
    lib.note(NEAR_CANDIDATE_1, msg['costs'])            # the point counts all the same
    assert len(lib.points) == before + 1
    assert lib.wanted(NEAR_CANDIDATE_1, 0.0) is None
    shifted = np.array(FAR) + [NEAR_TV / 2, -NEAR_TV / 2, 0.0]
    assert lib.wanted(FAR, 0.02) is not None and lib.wanted(shifted, 0.02, [FAR]) is None
    assert lib.wanted(loaded[0].P[1], 0.02) is None           # a candidate: C* known


def test_eviction_takes_the_least_recently_active_learned_strategy():
    C = np.array([[1.0, 9.0], [9.0, 1.0]])
    lib = StrategyLibrary(offline_held(C, [[1, 0], [0, 1]], ['a', 'b']), cap=4)
    for k, row in enumerate(([2.0, 3.0], [3.0, 2.0])):
        lib.add(Held(f'x{k}', np.array([0.5, 0.5]), np.array(row), False, serial=k,
                     last_active=k), active=0)
    lib.touch(2, 10)                            # x0 active at decision 10, x1 never since 1
    _, evicted = lib.add(Held('x2', np.array([0.4, 0.6]), np.array([2.5, 2.5]), False,
                              serial=2, last_active=11), active=0)
    assert evicted == ['x1'] and lib.ids == ['a', 'b', 'x0', 'x2']
    _, evicted = lib.add(Held('x3', np.array([0.6, 0.4]), np.array([2.4, 2.6]), False,
                              serial=3, last_active=12), active=2)     # x0 is active
    assert evicted == ['x2'] and lib.ids == ['a', 'b', 'x0', 'x3']
    full = StrategyLibrary(offline_held(C, [[1, 0], [0, 1]], ['a', 'b']), cap=2)
    with pytest.raises(LibraryFull):
        full.add(Held('y', np.array([0.5, 0.5]), np.array([2.0, 2.0]), False), active=0)


def test_forecast_is_each_rooms_find_without_changing_the_filter():
    filt = BeliefFilter(LABELS)
    filt.end_round('R4')
    before = (filt.p, filt.counts, filt.posterior, filt.rounds)
    rows = filt.forecast()
    assert all(np.array_equal(a, b) for a, b in zip(before, (filt.p, filt.counts,
                                                             filt.posterior, filt.rounds)))
    for j, room in enumerate(LABELS):
        other = BeliefFilter(LABELS)
        other.end_round('R4')
        assert np.allclose(rows[j], other.end_round(room))


# -- the runtime -------------------------------------------------------------------------------
def test_the_library_off_is_todays_runtime(loaded):
    bundle, domain = loaded
    rt = MissionRuntime(bundle, domain, belief_timeout=0.0)
    drv = Driver(rt, 'R4')
    drv.send('belief', FAR, LABELS)
    got = drv.run(30)
    assert rt.library is None and not rt.holding and rt.certificate() is None
    assert all('library' not in d.as_dict() for d in [rt.start] + got)
    assert rt.forecast([FAR]).notice.startswith('forecast ignored')


def test_adoption_happens_only_at_legal_switching_points(loaded):
    bundle, domain = loaded
    rt = runtime(loaded)
    lib = rt.library
    legal, apply = [], lib._apply
    lib._apply = lambda seq: (legal.append(lib.legal()), apply(seq))[1]
    drv = LibraryDriver(rt, ['R4'], forecast=False, beliefs=False)
    drv.send('battery', 100.0)
    drv.send('belief', list(bundle.P[0]), LABELS)       # a candidate: nothing to request
    drv.run(3)
    k = len(drv.decisions)
    drv.send('belief', list(bundle.P[2]), LABELS)       # S_3: θ switches, V is reset
    drv.run(k + 1)
    assert any(d.switched for d in drv.decisions[k:]) and not lib.legal()
    n = len(drv.decisions)
    drv.send('forecast', [FAR], LABELS)                 # answered at once, but V is not full
    assert lib.open and not legal
    drv.rounds(1)
    drv.run(len(drv.decisions) + 10)
    adopted = [k for k, d in enumerate(drv.decisions) if d.library['adopted']]
    assert legal == [True] and len(adopted) == 1 and events(drv) == ['adopted']
    found = [k for k in range(n, len(drv.decisions)) if domain.found[drv.decisions[k].g]]
    assert found and adopted[0] > found[0]              # after the goal was visited
    d = drv.decisions[adopted[0]]
    assert d.library['adopted'] == [short_id(lib.set.ids[3])] and d.library['size'] == 4
    assert len(rt.strategies) == 4 and rt.switcher.N == 4


def test_a_duplicate_is_not_added_but_counts_as_a_known_point(loaded):
    rt = runtime(loaded, gap_threshold=0.0)
    drv = LibraryDriver(rt, ['R4'], forecast=False)
    drv.send('battery', 100.0)
    drv.send('forecast', [NEAR_CANDIDATE_1], LABELS)
    drv.send('belief', FAR, LABELS)
    drv.run(5)
    assert events(drv)[0] == 'duplicate' and drv.library[0][1]['duplicate_of'] == \
        short_id(rt.library.set.ids[0])
    assert len(rt.library.set.points) == 3 + 3 + len(events(drv))
    assert rt.library.stats()['strategies_added'] == events(drv).count('adopted')


def test_the_cap_evicts_and_records_stay_readable(loaded):
    bundle, _ = loaded
    rt = runtime(loaded, cap=4)
    drv = LibraryDriver(rt, ['R4'], forecast=False)
    drv.send('battery', 100.0)
    drv.send('belief', list(bundle.P[0]), LABELS)
    points = ([0.6, 0.2, 0.2], [0.15, 0.1, 0.75], FAR)
    for q in points:
        drv.send('forecast', [q], LABELS)
        drv.run(len(drv.decisions) + 2)
    msgs = [m for _, m in drv.library]
    assert [m['event'] for m in msgs] == ['adopted'] * 3
    assert msgs[0]['evicted'] == [] and msgs[1]['evicted'] == [short_id(msgs[0]['id'])]
    assert msgs[2]['evicted'] == [short_id(msgs[1]['id'])]
    offline = [strategy_hash(bundle.strategy(i)) for i in range(3)]
    assert rt.library.set.ids == offline + [msgs[2]['id']]
    assert rt.library.stats()['library_size_max'] == 4 and len(rt.strategies) == 4
    for m in msgs:                                  # evicted ones can still be costed by id
        row, worst = rt.library.rows[short_id(m['id'])]
        assert row.tolist() == m['costs'] and worst == m['worst']
    ids = [short_id(i) for i in rt.library.set.ids]
    for d in drv.decisions[-5:]:                    # from/to index the set after the step
        assert d.library['to_id'] == ids[d.active] and d.as_dict()['to'] == d.active + 1
    full = runtime(loaded, cap=3)
    drv = LibraryDriver(full, ['R4'], forecast=False)
    drv.send('belief', FAR, LABELS)
    drv.run(3)
    assert events(drv) == ['full'] and len(full.strategies) == 3


# -- the worker process --------------------------------------------------------------------------
def drive(rt, rounds=2, humans=('R4', 'R8')):
    try:
        drv = LibraryDriver(rt, humans)
        drv.begin()
        return drv.rounds(rounds)
    finally:
        rt.close()


@pytest.fixture(scope='module')
def fast_run(loaded, tmp_path_factory):
    """A deterministic run with the real worker, written as a log."""
    bundle, domain = loaded
    drv = drive(runtime(loaded, source=SynthesisWorker(
        WorkerSpec(domain.name, domain.config_path), supersede=False)))
    path = tmp_path_factory.mktemp('library') / 'run.mcap'
    write_run(drv.result(), str(path))
    return drv, path


def test_deterministic_decisions_do_not_depend_on_the_workers_speed(loaded, fast_run):
    bundle, domain = loaded
    fast, _ = fast_run
    slow = drive(runtime(loaded, delay_s=0.5, source=None))      # the default worker, slowed
    assert 'adopted' in events(fast) and events(slow) == events(fast)

    def records(drv):               # start records name the worker's delay: not compared
        out = [d.as_dict() for d in drv.decisions]
        starts = [d['library']['settings'] for d in out if d['kind'] == 'start']
        assert starts and all(s.pop('delay_s') == drv.rt.library.settings.delay_s
                              for s in starts)
        return out
    assert records(slow) == records(fast)
    assert [(k, e[0], e[2:]) for k, e in enumerate(slow.events)] == \
        [(k, e[0], e[2:]) for k, e in enumerate(fast.events)]
    assert all(m['seconds'] >= 0.5 for _, m in slow.library)


def test_a_strategy_of_another_game_is_refused(loaded):
    class OtherGame(InlineSource):
        def submit(self, requests):
            super().submit(requests)
            for o in self.done:
                o.message['fingerprint'] = 'another game'
    rt = runtime(loaded, source=OtherGame(loaded[1]))
    drv = LibraryDriver(rt, ['R4'], forecast=False)
    drv.send('belief', FAR, LABELS)
    drv.run(3)
    assert events(drv) == ['failed'] and len(rt.strategies) == 3
    assert ('strategy library', 'WARN') == rt.diagnostics()[-1][:2]
    assert 'another game' in rt.diagnostics()[-1][2]


def test_a_crashing_worker_leaves_the_runtime_deciding_with_a_warning(loaded):
    rt = runtime(loaded, delay_s=60.0, source=None)
    try:
        drv = Driver(rt, 'R4')
        drv.send('belief', FAR, LABELS)
        while not rt.holding:
            drv.answer()
        deadline = time.monotonic() + 60.0
        while rt.library.source._busy is None:      # the request is running
            assert time.monotonic() < deadline
            rt.poll_library()
            time.sleep(0.05)
        os.kill(rt.library.source.pid, signal.SIGKILL)
        update = rt.wait_library(timeout=30.0)
        assert not rt.holding and 'crashed' in update.warning and update.decisions
        assert [m['event'] for m in update.library] == ['crashed']
        name, level, why = rt.diagnostics()[-1]
        assert (name, level) == ('strategy library', 'WARN') and 'crashed' in why
        n = len(drv.decisions)
        drv.run(n + 20)
        assert len(rt.strategies) == 3 and not rt.holding
    finally:
        rt.close()


def test_a_hanging_worker_is_killed_at_its_time_limit(loaded):
    rt = runtime(loaded, delay_s=60.0, time_limit=1.0, source=None)
    try:
        drv = Driver(rt, 'R4')
        drv.send('belief', FAR, LABELS)
        while not rt.holding:
            drv.answer()
        pid = None
        deadline = time.monotonic() + 60.0
        while pid is None or rt.library.source._busy is None:
            assert time.monotonic() < deadline
            rt.poll_library()
            pid = rt.library.source.pid
            time.sleep(0.05)
        t0 = time.monotonic()
        update = rt.wait_library(timeout=30.0)
        assert time.monotonic() - t0 < 10.0 and 'timeout' in update.warning
        assert rt.library.source.pid is None and rt.library.source.restarts == 1
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)
        drv.run(len(drv.decisions) + 20)
        assert not rt.holding and 'within the time limit' in update.library[0]['reason']
    finally:
        rt.close()


# -- replay and merging ---------------------------------------------------------------------------
def test_replay_reproduces_a_library_run_without_synthesis(loaded, fast_run, monkeypatch):
    bundle, domain = loaded
    drv, path = fast_run

    def no_synthesis(p):
        raise AssertionError('replay synthesized')
    monkeypatch.setattr(domain, 'synthesize', no_synthesis)
    res = replay.replay(str(path), domain=domain, bundle=bundle, belief_timeout=0.0)
    assert res.ok, res.divergence
    recorded = drv.result().decisions
    assert len(res.decisions) == len(recorded)
    for mine, rec in zip(res.decisions, recorded):      # log times are whole nanoseconds
        assert {k: mine[k] for k in replay.EXACT_FIELDS + ('goal', 'library')} == \
            {k: rec[k] for k in replay.EXACT_FIELDS + ('goal', 'library')}
        assert abs(mine['time'] - rec['time']) < 1e-8
    assert res.runtime.library.stats()['strategies_added'] == \
        drv.rt.library.stats()['strategies_added'] > 0


def test_replay_reproduces_a_free_running_run(loaded, tmp_path):
    """Free-running, an outcome is applied at whichever switching point follows its arrival;
    the log says which, and replay applies it there."""
    bundle, domain = loaded
    rt = runtime(loaded, mode='free', source=None)
    deadline = time.monotonic() + 120.0
    try:
        while not rt.library.source.ready:
            assert time.monotonic() < deadline, 'the worker did not start'
            time.sleep(0.05)
        drv = LibraryDriver(rt, ['R4', 'R8', 'R1'])
        drv.begin()
        while drv.found < 3 or 'adopted' not in events(drv):
            assert time.monotonic() < deadline, events(drv)
            time.sleep(0.01)            # the robot's inputs take time; the worker runs
            drv.answer()
    finally:
        rt.close()
    path = tmp_path / 'free.mcap'
    write_run(drv.result(), str(path))
    res = replay.replay(str(path), domain=domain, bundle=bundle, belief_timeout=0.0)
    assert res.ok, res.divergence
    assert len(res.decisions) == len(drv.result().decisions)
    assert res.runtime.library.set.ids == rt.library.set.ids


def tampered(path, tmp_path, change, name):
    def edit(topic, k, data):
        if topic == '/strategy_library':
            msg = json.loads(replay_text(data))
            if msg['event'] == 'adopted':
                change(msg)
                return encoder('std_msgs/msg/String')({'data': json.dumps(msg)})
        return data
    bad = tmp_path / f'{name}.mcap'
    _rewrite(path, bad, edit)
    return bad


def test_replay_rejects_a_tampered_logged_strategy(loaded, fast_run, tmp_path, capsys):
    bundle, domain = loaded
    _, path = fast_run

    def cost(msg):
        msg['costs'][0] += 1.0

    bad = tampered(path, tmp_path, cost, 'cost')
    with pytest.raises(LogError, match='costs .* differ from the recomputed'):
        replay.replay(str(bad), domain=domain, bundle=bundle, belief_timeout=0.0)

    def action(msg):
        table = bundles.decode_table(msg['strategy']['action'], 'action')
        table[table >= 0] = 0
        msg['strategy']['action'] = bundles.encode_table(table)

    bad = tampered(path, tmp_path, action, 'action')
    with pytest.raises(LogError, match='content hash'):
        replay.replay(str(bad), domain=domain, bundle=bundle, belief_timeout=0.0)
    assert rsr(['replay', str(bad), '--no-plot']) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and '/strategy_library message #' in err[0]


def test_synth_from_log_merges_the_learned_strategies(loaded, files, fast_run, tmp_path):
    bundle, domain = loaded
    config, bundle_path = files
    drv, path = fast_run
    out = tmp_path / 'merged.json'
    assert rsr(['synth', '--domain', 'service_robot', '--config', config, '--bundle',
                bundle_path, '--from-log', str(path), '--out', str(out)]) == 0
    merged = bundles.load(str(out))
    check_bundle(domain, merged)
    learned = [m for _, m in drv.library if m['event'] == 'adopted']
    assert len(merged['strategies']) == 3 + len(learned)
    assert np.allclose(merged.P[3:], [m['p'] for m in learned])
    assert np.allclose(merged.C[3:], [m['costs'] for m in learned])
    assert merged['epsilon'] == pytest.approx(
        polytopes.proposition1_epsilon(merged.C, merged.ell, merged.P))
    assert merged['epsilon'] >= bundle['epsilon']
    rt = MissionRuntime(merged, domain)                 # loads, re-checks every strategy
    assert len(rt.strategies) == 3 + len(learned)
    assert rsr(['verify', '--domain', 'service_robot', '--config', config, '--bundle',
                str(out), '--no-demo']) == 0


def test_synth_from_log_needs_learned_strategies(loaded, files, tmp_path, capsys):
    config, bundle_path = files
    bundle, domain = loaded
    drv = LibraryDriver(MissionRuntime(bundle, domain, belief_timeout=0.0), ['R4'])
    drv.begin()
    drv.run(10)
    empty = tmp_path / 'plain.mcap'
    write_run(drv.result(), str(empty))
    assert rsr(['synth', '--domain', 'service_robot', '--config', config, '--bundle',
                bundle_path, '--from-log', str(empty), '--out', str(tmp_path / 'x.json')]) == 2
    assert 'no strategy adopted' in capsys.readouterr().err
