"""The wire formats (rsr_ros.runtime.wire): one strictness for the node, replay and report."""
from types import SimpleNamespace as NS

import numpy as np
import pytest

from rsr_ros.runtime import wire
from rsr_ros.runtime.mission import MissionRuntime


def belief_msg(values, label='R1|R4|R8'):
    n = len(label.split('|'))
    return NS(layout=NS(dim=[NS(label=label, size=n, stride=n)], data_offset=0),
              data=list(values))


@pytest.fixture(scope='module')
def runtime():
    return MissionRuntime.from_files()


def test_decode_belief_accepts_exactly_what_the_runtime_accepts(runtime):
    """Random near-distributions: the parser and the runtime agree on every one, so a
    belief the switcher used is one replay can feed (and vice versa)."""
    rng = np.random.default_rng(7)
    agree = {True: 0, False: 0}
    for _ in range(500):
        p = rng.dirichlet([1, 1, 1])
        kind = rng.integers(4)
        if kind == 1:
            p = p + rng.normal(0, 1e-6, 3)           # around the sum tolerance
        elif kind == 2:
            p[rng.integers(3)] = -abs(rng.normal(0, 1e-3))
        elif kind == 3:
            p[rng.integers(3)] = np.nan
        try:
            decoded = wire.decode_belief(belief_msg(p))
            ok = True
        except wire.WireError:
            ok = False
        rt_ok = runtime.on_belief(dict(zip(('R1', 'R4', 'R8'), p)), 0.0).rejected is None
        assert ok == rt_ok, p
        agree[ok] += 1
        if ok:
            assert list(decoded.values()) == [float(v) for v in p]
    assert agree[True] > 100 and agree[False] > 100


def test_observation_round_trip_and_errors():
    assert wire.parse_observation(wire.format_observation('R4', False)) == ('R4', False)
    with pytest.raises(wire.WireError, match='outcome'):
        wire.parse_observation('R4:maybe')


def test_decision_record_round_trip_and_bombs():
    rec = {'kind': 'start', 'time': 1.5, 'g': 0}
    text = wire.decision_record(rec, seq=3, consumed={'pose': 7}, trigger='pose')
    back = wire.parse_decision_record(text)
    assert back['seq'] == 3 and back['stamp'] == 1.5 and back['consumed'] == {'pose': 7}
    with pytest.raises(wire.WireError, match='nested deeper'):
        wire.parse_decision_record('[' * 100_000 + ']' * 100_000)
    with pytest.raises(wire.WireError, match='not a JSON object'):
        wire.parse_decision_record('[1, 2]')
    with pytest.raises(wire.WireError, match='not JSON'):
        wire.parse_decision_record('{"a": ')


@pytest.mark.parametrize('text, depth', [
    ('', 0), ('3', 0), ('[]', 1), ('{"a": [1, {"b": []}]}', 4), ('[[]][[[]]]', 3),
    ('"[[["', 3), (']]', 0), ('{"é": "ü[" }', 2)])
def test_json_depth_counts_brackets(text, depth):
    """The nesting bound parsers check before json recurses (brackets in strings count)."""
    assert wire.json_depth(text) == depth


def test_message_keys():
    stamp = NS(header=NS(stamp=NS(sec=2, nanosec=5)))
    assert wire.message_key('pose', stamp, 9) == 2_000_000_005
    assert wire.message_key('observation', None, 9) == 9
    assert wire.message_key('belief', belief_msg([0.5, 0.25, 0.25]), 1) == [0.5, 0.25, 0.25]
