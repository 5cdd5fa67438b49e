"""The runtime strategy library with its real worker process (``spawn``, a few seconds
each): a crashing or hanging worker, deterministic decisions whatever the worker's speed,
replay of deterministic and free-running runs without synthesis, a tampered logged strategy,
and ``rsr synth --from-log``.
"""
import json
import os
import signal
import time

import numpy as np
import pytest
from test_library import events, FAR, LABELS, LibraryDriver, runtime
from test_replay import _rewrite, replay_text
from test_runtime import Driver

from rsr_ros.apps.cli import main as rsr
from rsr_ros.apps.loop.record import encoder, write_run
from rsr_ros.bundle import format as bundles
from rsr_ros.core import polytopes
from rsr_ros.domains.integrity import check_bundle
from rsr_ros.logs import replay
from rsr_ros.logs.reader import LogError
from rsr_ros.runtime.mission import MissionRuntime
from rsr_ros.runtime.worker import SynthesisWorker, WorkerSpec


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


def test_replay_rejects_a_tampered_logged_strategy(loaded, files, fast_run, tmp_path, capsys):
    bundle, domain = loaded
    config, bundle_path = files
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
    assert rsr(['replay', str(bad), '--no-plot', '--bundle', bundle_path,
                '--config', config]) == 2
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
