"""Replay of loop logs: reproduces, tampering is caught and named, bad MCAPs are clear."""
import json
from pathlib import Path

import numpy as np
import pytest

from rsr_ros.apps.cli import main as rsr
from rsr_ros.apps.loop.engine import Engine
from rsr_ros.apps.loop.record import encoder, write_run
from rsr_ros.logs import playback, replay
from rsr_ros.logs.reader import LogError
from rsr_ros.logs.writer import McapWriter


@pytest.fixture(scope='module')
def run_log(tmp_path_factory):
    result = Engine('switching', seed=2, rounds=2).run()
    path = tmp_path_factory.mktemp('replay') / 'run.mcap'
    write_run(result, str(path))
    return path, result


def test_log_opens_with_rosbags_and_mcap_ros2(run_log):
    from mcap_ros2.reader import read_ros2_messages
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import get_typestore, Stores
    path, result = run_log
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        n = sum(1 for c, _, raw in reader.messages() if reader.deserialize(raw, c.msgtype))
        topics = {c.topic for c in reader.connections}
    assert n > 1000 and {'/amcl_pose', '/decision', '/goal_pose', '/belief'} <= topics
    assert sum(1 for m in read_ros2_messages(str(path)) if m.ros_msg is not None) == n
    records = [json.loads(m.ros_msg.data) for m in read_ros2_messages(str(path), ['/decision'])]
    assert [r['seq'] for r in records] == list(range(len(result.decisions)))


def test_replay_reproduces_every_decision(run_log):
    path, result = run_log
    res = replay.replay(str(path))
    assert res.ok, res.divergence
    assert res.mode == 'decision' and not res.rejected

    def key(d):
        return tuple(d[f] for f in replay.EXACT_FIELDS) + (d['goal'],)
    assert [key(d) for d in res.decisions] == [key(d) for d in result.decisions]
    # log times are whole nanoseconds: decision times agree to that
    pairs = zip(res.decisions, result.decisions)
    assert all(abs(a['time'] - b['time']) < 1e-8 for a, b in pairs)
    assert res.checked >= len(result.decisions)
    assert rsr(['replay', str(path), '--no-plot']) == 0


#: What a replayed log is kept as (replay.RunLog): numbers, strings and their containers.
PLAIN = (float, int, str, bool, type(None))


def _plain(value) -> bool:
    if isinstance(value, (tuple, list)):
        return all(_plain(v) for v in value)
    if isinstance(value, dict):
        return all(_plain(k) and _plain(v) for k, v in value.items())
    return isinstance(value, PLAIN)


def test_replay_keeps_compact_tuples_not_messages(run_log):
    """The log is streamed: no decoded message object is kept, one event per input."""
    path, result = run_log
    run = replay.replay(str(path)).run
    for name in ('inputs', 'keys', 'decisions', 'goals', 'active', 'truths', 'beliefs'):
        assert _plain(getattr(run, name)), name
    assert sum(map(len, run.inputs.values())) == len(replay.input_events(run)) > 1000
    assert len(run.decisions) == len(result.decisions)
    assert run.end == max(run.last.values()) > 0.0


def test_series_at_stamps_times_each_look_when_it_was_made():
    """The report times a sighting by the simulator's stamp of the look, not by when the
    recorder received it (load moves the latter): stamp order, log time where no stamp."""
    from rsr_ros.logs.runlog import RunLog
    run = RunLog('x.mcap')
    run.inputs['observation'] = [(10.3, '/human_observation', 0, 'observation', ('R1', False)),
                                 (10.25, '/human_observation', 1, 'observation', ('R4', True)),
                                 (11.0, '/human_observation', 2, 'observation', ('R8', True))]
    run.stamps = {('observation', 0): 10.2, ('observation', 1): 10.1}
    assert run.series('observation') == [(10.3, 'R1', False), (10.25, 'R4', True),
                                         (11.0, 'R8', True)]
    assert run.series('observation', at_stamps=True) == [(10.1, 'R4', True),
                                                         (10.2, 'R1', False),
                                                         (11.0, 'R8', True)]


def _rewrite(src, dst, change):
    """Copy a log, letting change(topic, index, data) alter a message's CDR bytes."""
    from rsr_ros.logs.reader import open_log
    log = open_log(str(src))
    with McapWriter(str(dst)) as w:
        counts = {}
        for m in log.messages():
            w.add_topic(m.topic, m.schema)
            k = counts[m.topic] = counts.get(m.topic, -1) + 1
            w.write(m.topic, change(m.topic, k, m.data), m.log_time_ns)


def test_tampered_decision_exits_one_naming_message(run_log, tmp_path, capsys):
    path, result = run_log
    target = next(i for i, d in enumerate(result.decisions) if d['kind'] == 'step'
                  and d['a'] != result.decisions[i - 1]['a'])

    def change(topic, k, data):
        if topic == '/decision' and k == target:
            rec = json.loads(replay_text(data))
            rec['a'] = (rec['a'] + 1) % 5
            return encoder('std_msgs/msg/String')({'data': json.dumps(rec)})
        return data
    bad = tmp_path / 'bad.mcap'
    _rewrite(path, bad, change)
    res = replay.replay(str(bad))
    assert not res.ok
    assert (res.divergence.topic, res.divergence.index, res.divergence.field) == \
        ('/decision', target, 'a')
    # the replay stopped at the input whose decisions diverged: no later one was fed
    assert target < len(res.decisions) < len(result.decisions)
    assert res.inputs < len(replay.input_events(res.run))
    assert rsr(['replay', str(bad), '--no-plot']) == 1
    out = capsys.readouterr().out
    assert f'/decision message #{target} at t = ' in out


def test_tampered_observation_changes_the_replay(run_log, tmp_path):
    path, _ = run_log

    def change(topic, k, data):      # the first look sees nobody where the log saw someone
        if topic == '/human_observation':
            rec = json.loads(replay_text(data))
            if rec['seen']:
                return encoder('std_msgs/msg/String')({'data': json.dumps({**rec,
                                                                          'seen': False})})
        return data
    bad = tmp_path / 'obs.mcap'
    _rewrite(path, bad, change)
    res = replay.replay(str(bad))
    assert not res.ok and res.divergence.topic == '/decision'


def test_replay_plays_the_domain_the_log_names(tmp_path, capsys):
    """A log of the robust demo game replays with a plain `rsr replay` (its start record
    names the domain); a log naming none is the switcher's default domain, an unknown name
    is one line and exit 2."""
    from rsr_ros import domains
    result = Engine('switching', seed=3, rounds=1,
                    domain=domains.get('service_robot_robust')).run()
    path = tmp_path / 'robust.mcap'
    write_run(result, str(path))
    assert result.decisions[0]['domain'] == 'service_robot_robust'
    assert all('domain' not in d for d in result.decisions if d['kind'] != 'start')
    res = replay.replay(str(path))
    assert res.ok, res.divergence
    assert res.runtime.domain.name == 'service_robot_robust'
    assert rsr(['replay', str(path), '--no-plot']) == 0

    def rename(name):
        def change(topic, k, data):
            if topic == '/decision' and k == 0:
                rec = json.loads(replay_text(data))
                if name is None:            # an older log: no domain, game or bundle named
                    for key in ('domain', 'fingerprint', 'bundle_sha256'):
                        del rec[key]
                else:
                    rec['domain'] = name
                return encoder('std_msgs/msg/String')({'data': json.dumps(rec)})
            return data
        return change
    unnamed = tmp_path / 'unnamed.mcap'
    _rewrite(path, unnamed, rename(None))
    assert replay.runtime_for([{'kind': 'start'}]).domain.name == replay.DEFAULT_DOMAIN
    assert not replay.replay(str(unnamed)).ok     # the default game is not the robust one
    capsys.readouterr()
    unknown = tmp_path / 'unknown.mcap'
    _rewrite(path, unknown, rename('no_such_domain'))
    assert rsr(['replay', str(unknown), '--no-plot']) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and 'no_such_domain' in err[0]


def replay_text(cdr: bytes) -> str:
    from mcap_ros2._dynamic import generate_dynamic

    from rsr_ros.logs import msgdefs
    dec = generate_dynamic('std_msgs/msg/String', msgdefs.full_definition('std_msgs/msg/String'))
    return dec['std_msgs/msg/String'](cdr).data


def test_truncated_log_replays_the_intact_part(run_log, tmp_path, capsys):
    path, _ = run_log
    data = Path(path).read_bytes()
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(data[:len(data) // 2])
    res = replay.replay(str(cut))
    assert res.recovered and res.problem
    assert res.ok, res.divergence        # a prefix of the decisions, all reproduced
    assert 0 < len(res.run.decisions) < len(replay.replay(str(path)).run.decisions)
    assert rsr(['replay', str(cut), '--no-plot']) == 0
    assert 'not intact' in capsys.readouterr().out


def test_bad_files_give_a_clear_error(tmp_path, capsys):
    junk = tmp_path / 'junk.mcap'
    junk.write_bytes(b'this is not an mcap file at all')
    with pytest.raises(LogError, match='not an MCAP file'):
        replay.replay(str(junk))
    assert rsr(['replay', str(junk)]) == 2
    assert 'not an MCAP file' in capsys.readouterr().err
    empty = tmp_path / 'empty.mcap'
    empty.write_bytes(b'')
    assert rsr(['replay', str(empty)]) == 2
    assert rsr(['replay', str(tmp_path / 'missing.mcap')]) == 2


def test_play_schedule_keeps_timing(run_log):
    path, _ = run_log
    items, log = playback.play_schedule(str(path), rate=10.0)
    assert log.intact and items[0].delay == 0.0
    assert all(a.delay <= b.delay for a, b in zip(items, items[1:]))
    assert items[-1].delay == pytest.approx(log.summary()['duration_s'] / 10.0, rel=1e-3)
    latched = {i.topic: i.qos for i in items}['/goal_pose']
    assert latched[0]['durability'] == 'transient_local'


def test_inputs_are_fed_in_the_order_the_switcher_consumed_them():
    """The recorder saw observation then belief; the switcher took the belief first."""
    from rsr_ros.logs.replay import consumption_order
    events = [(1.0, '/human_observation', 0, 'observation', ('R1', True)),
              (1.1, '/belief', 0, 'belief', ([0.5, 0.3, 0.2],)),
              (2.0, '/odom', 0, 'pose', (1.0, 3.0))]
    records = [
        {'seq': 0, 'consumed': {'observation': 0, 'belief': 0, 'pose': 0}, 'trigger': 'start'},
        {'seq': 1, 'consumed': {'observation': 1, 'belief': 1, 'pose': 0},
         'trigger': 'observation'}]
    order = [e[3] for e in consumption_order(events, records)]
    assert order == ['belief', 'observation', 'pose']
    # without the counts (an in-process log) the log order stands
    assert [e[3] for e in consumption_order(events, [{'seq': 0}])] == \
        ['observation', 'belief', 'pose']


def _scanned_order(events, records, keys):
    """consumption_order as a plain scan of the rest of the log per record (the definition
    the indexed search must equal)."""
    from rsr_ros.logs.replay import BELIEF_SLACK_S, STAMPED_KINDS
    by_kind = {}
    for ev in events:
        by_kind.setdefault(ev[3], []).append(ev)
    pos, out = dict.fromkeys(by_kind, 0), []
    for rec in sorted(records, key=lambda r: r.get('seq', 0)):
        batch, last = [], None
        for kind, evs in by_kind.items():
            want = rec['consumed'].get(kind)
            if want in (None, 0):
                continue
            key = keys[kind]
            match = [j for j in range(pos[kind], len(evs)) if key[evs[j][2]] == want]
            if not match and kind in STAMPED_KINDS:
                match = [j for j in range(pos[kind], len(evs)) if key[evs[j][2]] < want][-1:]
            if not match:
                continue
            j = match[0]
            if kind == 'belief' and len(match) > 1:
                before = [m for m in match if evs[m][0] <= rec.get('stamp', 0.0) + BELIEF_SLACK_S]
                j = before[-1] if before else j
            batch += evs[pos[kind]:j + 1]
            pos[kind] = j + 1
            if kind == rec.get('trigger'):
                last = evs[j]
        batch.sort(key=lambda e: (e is last, e[0]))
        out += batch
    tail = [ev for kind, evs in by_kind.items() for ev in evs[pos[kind]:]]
    return out + sorted(tail, key=lambda e: e[0])


@pytest.mark.parametrize('seed', range(40))
def test_the_indexed_consumption_order_is_the_scan(seed):
    """Random logs: stamps with readings the recorder missed, observation counts, beliefs
    keyed by sequence number or (older logs) by repeating values; records naming messages
    that are, are not, or are not yet in the log."""
    from rsr_ros.logs.replay import consumption_order
    rng = np.random.default_rng(seed)
    events, keys = [], {'pose': [], 'battery': [], 'observation': [], 'belief': []}
    by_values = bool(seed % 2)
    for i in range(300):
        t = 0.05 * i
        for kind in ('pose', 'battery'):
            if rng.random() < 0.9:              # the recorder logged this reading
                keys[kind].append(int(t * 1e9) + 1_700_000_000_000_000_000)
                events.append((t, f'/{kind}', len(keys[kind]) - 1, kind, ()))
        if rng.random() < 0.05:
            keys['observation'].append(len(keys['observation']) + 1)
            events.append((t, '/obs', len(keys['observation']) - 1, 'observation', ()))
        if rng.random() < 0.1:
            n = len(keys['belief'])
            keys['belief'].append([0.5, 0.25, 0.25] if by_values and rng.random() < 0.5
                                  else ([0.1 * (n % 3), 0.5, 0.4] if by_values else n + 1))
            events.append((t, '/belief', n, 'belief', ()))
    records = []
    for seq in range(40):
        consumed = {}
        for kind, ks in keys.items():
            if ks and rng.random() < 0.8:
                k = ks[min(len(ks) - 1, int(len(ks) * (seq + rng.random()) / 40))]
                consumed[kind] = k + int(rng.integers(0, 3)) if type(k) is int else k
        records.append({'seq': seq, 'stamp': 0.4 * seq, 'consumed': consumed,
                        'trigger': rng.choice(list(keys))})
    got = consumption_order(events, records, keys)
    want = _scanned_order(events, records, keys)
    assert len(got) == len(want) and all(a is b for a, b in zip(got, want))
