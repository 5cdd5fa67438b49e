"""The runtime strategy library (issue 17 items 1–3): the maths of a growing set
(certificates that contain C*(p), S_k relative to the set, dedupe, eviction), and the runtime
side with an in-process source: adoption only at legal switching points, duplicates, the cap.

The test service robot (conftest ``loaded``) synthesizes in ~0.05 s.  The worker process,
replay and merging are test_library_worker.py.
"""
from types import SimpleNamespace

from conftest import synthetic
import numpy as np
import pytest
from test_runtime import Driver

from rsr_ros.core import polytopes
from rsr_ros.core.library import (Held, LibraryFull, NEAR_TV, offline_held, short_id,
                                  strategy_hash, StrategyLibrary)
from rsr_ros.runtime.belief import BeliefFilter
from rsr_ros.runtime.library import LibrarySettings
from rsr_ros.runtime.mission import MissionRuntime
from rsr_ros.runtime.worker import OK, Outcome, synthesize_checked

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
