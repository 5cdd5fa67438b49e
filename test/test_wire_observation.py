"""The stamped observation message (issue 11, item 5) and the older names of input topics."""
import pytest

from rsr_ros.runtime import wire


def test_stamped_observation_round_trips_and_the_old_form_is_still_accepted():
    text = wire.format_stamped_observation('R4', True, 12.5, 0.9)
    assert text == '{"confidence": 0.9, "room": "R4", "seen": true, "stamp": 12.5}'
    assert wire.parse_stamped_observation(text) == wire.Observation('R4', True, 12.5, 0.9)
    assert wire.parse_observation(text) == ('R4', True)
    assert wire.parse_stamped_observation('R8:not_seen') == wire.Observation('R8', False)
    minimal = wire.parse_stamped_observation('{"room": "R1", "seen": false}')
    assert (minimal.stamp, minimal.confidence) == (None, None)


@pytest.mark.parametrize('text, words', [
    ('{"room": "R4"}', 'needs "room"'),
    ('{"room": "R4", "seen": "yes"}', 'needs "room"'),
    ('{"room": "", "seen": true}', 'needs "room"'),
    ('{"room": "R4", "seen": true, "stamp": -1}', 'stamp must be'),
    ('{"room": "R4", "seen": true, "stamp": NaN}', 'stamp must be'),
    ('{"room": "R4", "seen": true, "confidence": 1.5}', 'confidence must be'),
    ('{"room": "R4", "seen": true, "confidence": true}', 'confidence must be'),
    ('{"room": "R4", "seen": true, "where": 1}', "unknown key 'where'"),
    ('{"room": {"R4": 1}, "seen": true}', 'flat JSON'),
    ('{"room": "R4", "seen": tru', 'not JSON'),
    ('["R4", true]', 'R4'),
    ('{' + ' ' * 2000 + '}', 'longer than'),
])
def test_bad_stamped_observations_name_the_problem(text, words):
    with pytest.raises(wire.WireError, match=words):
        wire.parse_stamped_observation(text)
    with pytest.raises(wire.WireError):
        wire.parse_observation(text)


def test_older_logs_are_read_through_the_legacy_topic_names():
    assert wire.INPUT_TOPICS['/amcl_pose'] == 'pose'
    assert wire.INPUT_TOPICS['/battery_state'] == 'battery'
    assert wire.log_topic({'/odom': [], '/battery': []}, '/amcl_pose') == '/odom'
    assert wire.log_topic({'/odom': [], '/amcl_pose': []}, '/amcl_pose') == '/amcl_pose'
    assert wire.log_topic({'/battery_state': []}, '/battery_state') == '/battery_state'
    assert wire.log_topic({}, '/belief') == '/belief'
