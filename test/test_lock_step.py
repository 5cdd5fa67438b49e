"""Lock-step wire formats: beliefs identified by a sequence number, the handshake."""
from types import SimpleNamespace as NS

import pytest

from rsr_ros.logs import replay
from rsr_ros.runtime import handshake, wire
from rsr_ros.runtime.horizon import Horizon


def belief(values, seq=None):
    dims = [NS(label='R1|R4|R8', size=3, stride=3)]
    if seq is not None:
        dims.append(NS(**wire.belief_seq_dimension(seq)))
    return NS(layout=NS(dim=dims, data_offset=0), data=list(values))


def test_equal_beliefs_are_told_apart_by_their_sequence_number():
    """Finding 1: a periodic re-publication has the values of the belief a decision used;
    keyed by values, replay could feed the wrong one.  Keyed by seq, each is unique."""
    p = [0.5, 0.25, 0.25]
    first, again = belief(p, 7), belief(p, 8)
    assert wire.decode_belief(first) == wire.decode_belief(again)
    assert wire.message_key('belief', first, 1) == 7
    assert wire.message_key('belief', again, 2) == 8
    assert wire.message_key('belief', belief(p), 1) == p      # older logs: by values


@pytest.mark.parametrize('label,size,stride', [('seq:0', 1, 1), ('seq:x', 1, 1),
                                               ('rooms', 1, 1), ('seq:3', 2, 1),
                                               ('seq:3', 1, 2)])
def test_a_bad_identity_dimension_is_refused(label, size, stride):
    msg = belief([0.5, 0.25, 0.25])
    msg.layout.dim.append(NS(label=label, size=size, stride=stride))
    with pytest.raises(wire.WireError, match='identity dimension'):
        wire.decode_belief(msg)


def test_replay_feeds_the_belief_the_decision_names():
    """Two beliefs with equal values; the decision consumed the second (seq 2)."""
    p = [0.5, 0.25, 0.25]
    keys = {'belief': [wire.message_key('belief', belief(p, seq), seq) for seq in (1, 2)]}
    events = [(1.0, '/belief', 0, 'belief', (dict(zip('abc', p)),)),
              (2.0, '/belief', 1, 'belief', (dict(zip('abc', p)),))]
    rec = wire.parse_decision_record(wire.decision_record(
        {'time': 2.0, 'kind': 'k'}, 1, consumed={'belief': 2}, trigger='belief'))
    order = replay.consumption_order(events, [rec], keys)
    assert [e[2] for e in order] == [0, 1]


def test_ack_round_trip_and_refusals():
    text = handshake.format_ack('switcher_node', {'pose': 5, 'observation': 2, 'belief': 3},
                                goal=(1.0, 3.0, 4), horizon=Horizon(near=((1.0, 3.0, 0.35),)))
    rec = handshake.parse(text)
    assert {k: rec[k] for k in ('node', 'pose', 'battery', 'observation', 'belief', 'mark')} \
        == {'node': 'switcher_node', 'pose': 5, 'battery': 0, 'observation': 2, 'belief': 3,
            'mark': 0}
    assert rec['goal'] == (1.0, 3.0, 4)
    assert rec['horizon'] == Horizon(near=((1.0, 3.0, 0.35),))
    # a reader of the counts only (belief_node) skips the horizon, counts and goal the same
    light = handshake.parse(text, horizon=False)
    assert light['horizon'] is None and {k: v for k, v in light.items() if k != 'horizon'} \
        == {k: v for k, v in rec.items() if k != 'horizon'}
    for bad in ('{"node": "nav2"}', '{"node": "belief_node", "pose": -1}', '[1]', 'x',
                '{"node": "belief_node", "goal": [1, "a", 2]}',
                '{"node": "belief_node", "horizon": {"near": [[1, 2]]}}',
                '{"node": "belief_node", "horizon": {"bogus": 1}}',
                '{"node": "sim_node", "mark": 1}', '{"node": "sim_node", "time": 1, "for": ["x"]}',
                '[' * 40 + ']' * 40):
        with pytest.raises(wire.WireError):
            handshake.parse(bad)
    with pytest.raises(wire.WireError):
        handshake.format_ack('other', {})


def test_mark_round_trip():
    sent = {'pose': 11, 'battery': 12, 'observation': 2, 'navigation': 3}
    rec = handshake.parse(handshake.format_mark(7, 1.25, sent, hold=True, belief=True,
                                                wait_for=('switcher_node',)))
    assert rec == {'node': 'sim_node', 'mark': 7, 'time': 1.25, 'hold': True, 'belief': True,
                   'for': ['switcher_node'], **sent}


def test_replay_of_a_lock_step_log_runs_on_the_inputs_stamps():
    """A lock-stepped switcher's clock is its inputs' stamps, merged in stamp order: replay
    orders by the stamps (not the recorder's receive times) and feeds each input at the
    newest stamp so far, a belief at the inputs' time before it."""
    from rsr_ros.logs.runlog import input_events, retimed, RunLog
    run = RunLog('x.mcap')
    run.inputs['battery'] = [(5.0, '/battery_state', 0, 'battery', (50.0, 1.0))]
    run.inputs['pose'] = [(1.1, '/amcl_pose', 0, 'pose', (0.0, 0.0))]
    run.inputs['belief'] = [(1.05, '/belief', 0, 'belief', ({'R1': 1.0},))]
    run.stamps = {('battery', 0): 1.0, ('pose', 0): 2.0}
    assert [e[3] for e in input_events(run)] == ['belief', 'pose', 'battery']
    events = input_events(run, at_stamps=True)
    assert [e[3] for e in events] == ['battery', 'belief', 'pose']
    assert [e[0] for e in retimed(events, run)] == [1.0, 1.0, 2.0]
    assert wire.INPUT_CLOCK == 'inputs'
